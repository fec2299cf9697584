"""Serve a folder over HTTP with byte ranges and CORS, for Lichtblick's remote-file source.

    python docs/scripts/serve_range.py FOLDER PORT

Lichtblick (``?ds=remote-file&ds.url=...``) reads an MCAP file in pieces with ``Range:``
requests from another origin than the app's, so it needs ``206 Partial Content`` with
``Content-Range`` and ``Access-Control-Allow-Origin``/``-Expose-Headers``;
``python -m http.server`` sends neither. Listens on 127.0.0.1 only. Used to make the
screenshots of docs/viewers.md (both the built app and the log folder are served with it).
"""

from __future__ import annotations

import os
import sys
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer


class RangeHandler(SimpleHTTPRequestHandler):
    def end_headers(self):
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Access-Control-Expose-Headers",
                         "Content-Range, Content-Length, Accept-Ranges")
        self.send_header("Access-Control-Allow-Headers", "Range")
        self.send_header("Accept-Ranges", "bytes")
        super().end_headers()

    def do_OPTIONS(self):
        self.send_response(204)
        self.end_headers()

    def log_message(self, *args):
        pass

    def send_head(self):
        rng = self.headers.get("Range")
        path = self.translate_path(self.path)
        if not rng or not rng.startswith("bytes=") or not os.path.isfile(path):
            return super().send_head()
        size = os.path.getsize(path)
        first, _, last = rng[len("bytes="):].partition("-")
        a = int(first) if first else max(size - int(last), 0)  # "bytes=-N": the last N
        b = min(int(last), size - 1) if first and last else size - 1
        if a >= size or a > b:
            self.send_response(416)
            self.send_header("Content-Range", f"bytes */{size}")
            self.end_headers()
            return None
        with open(path, "rb") as f:
            f.seek(a)
            body = f.read(b - a + 1)
        self.send_response(206)
        self.send_header("Content-Type", self.guess_type(path))
        self.send_header("Content-Range", f"bytes {a}-{b}/{size}")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)
        return None


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    folder, port = sys.argv[1], int(sys.argv[2])
    ThreadingHTTPServer(("127.0.0.1", port),
                        partial(RangeHandler, directory=folder)).serve_forever()
