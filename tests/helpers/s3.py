"""A real S3 server on 127.0.0.1 for the object-store tests: moto's server mode, started once
per test process, and a fresh bucket a test. Without moto installed these tests fail: the
object-store lake is part of the product (``make install`` installs moto)."""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

_buckets = itertools.count()

ENV = {
    "AWS_ACCESS_KEY_ID": "riotlog-test",
    "AWS_SECRET_ACCESS_KEY": "riotlog-test",
    "AWS_REGION": "us-east-1",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class S3Server:
    """``moto_server`` on a free port of 127.0.0.1; ``env`` points a client at it."""

    def __init__(self, log: Path) -> None:
        self.port = free_port()
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(self.port)],
            stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while True:
            try:
                urllib.request.urlopen(self.endpoint + "/moto-api/", timeout=1)
                break
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"moto's S3 server did not start; its output: {log}")
                time.sleep(0.1)
        self.env = {**ENV, "AWS_ENDPOINT_URL": self.endpoint}

    def bucket(self) -> str:
        """A new, empty bucket; its name."""
        name = f"riotlog-test-{os.getpid()}-{next(_buckets)}"
        req = urllib.request.Request(f"{self.endpoint}/{name}", method="PUT")
        urllib.request.urlopen(req, timeout=10)
        return name

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)
        self._log.close()
