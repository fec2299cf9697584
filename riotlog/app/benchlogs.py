"""``riotlog bench logs`` and ``riotlog bench replay``: log I/O against a floor measured in the
same run, repeats interleaved, medians and their spread reported.

``logs``: real-sized logs of Vicon-room sequences (the first ones of an OxIOD tree given with
``root``, or synthetic ones of :data:`SYNTH_MINUTES` each), ingested with ``--jobs 1``, with
:data:`HELD_VERSIONS` estimate versions written into each. The floor of the write and infer
ratios is that ingest, so the sequences are Vicon-room ones, real or synthetic alike: their
ingest costs the same a sample (4.5-5.4 µs of CPU here, real and synthetic), and so do a
version's write and infer on any log. A large-scale sequence's ingest costs about three
times as much a sample (its Tango ground truth is aligned by a lag search) and would
flatter both ratios: ``docs/performance.md``. Three comparisons, each repeat running the
sides back to back in alternating order:

* reading: the channels ``infer`` reads (``/imu`` and ``/gt/pose``) through the bulk reader,
  decoded to arrays, against the ``mcap`` package's reader iterating the same channels' messages
  (not decoding them); each round's bulk time is the median of :data:`BULK_READS` reads;
  ``read_speedup`` = mcap / bulk, target >= :data:`TARGET_READ_SPEEDUP`.
* writing: one more version written into every log (each already holding the others) against
  ingesting the same sequences with ``--jobs 1``; the version's positions (the ground truth
  moved by a metre) are read before the clock starts, so the write side times the write
  alone; ``write_ratio`` = write / ingest, target <= :data:`TARGET_WRITE_RATIO`.
* inferring: ``riotlog infer stationary --log`` of every log (reading each, estimating,
  writing its version: :func:`riotlog.app.estimators.infer`, what the command calls), the logs
  holding :data:`HELD_VERSIONS` + 1 other versions, against the same ingest, in the same
  rounds; ``infer_ratio`` = infer / ingest, target <= :data:`TARGET_INFER_RATIO`.

``replay``: one such log with four versions served by :func:`riotlog.view.replay.serve`
unpaced to a WebSocket client subscribed to every channel; ``realtime_factor`` = the log's
duration / the wall time from the first message received to the last, ``messages_per_s`` the
messages received a second (every message must arrive). The floor is the same client reading
the same number of frames of the same sizes from a plain socket, so the figure says what the
replay costs beyond moving the bytes.

Spread: (max - min) / median of the repeats, for each median reported.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from riotlog.timing import DEFAULT_REPEATS, interleaved, median_of, summarise

TARGET_READ_SPEEDUP = 10.0
TARGET_WRITE_RATIO = 1.0
TARGET_INFER_RATIO = 1.5
TARGET_REALTIME_FACTOR = 50.0
HELD_VERSIONS = 3
SYNTH_MINUTES = 4.0  #: OxIOD's sequences run 2 to 6 minutes
BENCH_VERSION = "bench-write"
#: the bulk reader takes a tenth of a second against the mcap reader's two: one read of it
#: swings with whatever else the machine does then, so each round's is the median of this many
BULK_READS = 5


# --- the logs ------------------------------------------------------------------------------------
def _sources(root: Path | None, sequences: int, tmp: Path,
             minutes: float = SYNTH_MINUTES) -> tuple[Path, str]:
    """An OxIOD tree of ``sequences`` Vicon-room sequences: the first ones under ``root``
    (linked; large-scale ones passed over), or synthetic ones; and what they are, in words."""
    from riotlog.errors import RiotlogError
    from riotlog.ingest import oxiod, synth
    from riotlog.schemas import names

    out = tmp / "oxiod"
    if root is None:
        synth.synthesize(out, seed=1, sequences=sequences, minutes=minutes)
        return out, f"synthetic Vicon-room sequences of {minutes:g} min"
    found = [s for s in oxiod.discover(Path(root)).sequences if s.gt_source == names.GT_VICON]
    if len(found) < sequences:
        raise RiotlogError(f"{root}: {len(found)} Vicon-room sequences, the benchmark wants "
                           f"{sequences}")
    found = found[:sequences]
    for src in found:
        for f in (src.imu_path, src.vicon_path):
            link = out / f.relative_to(root)
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(f.resolve())
    return out, f"Vicon-room sequences of {root}, its first ones"


Poses = tuple  #: (t_ns, pos, quat) of a log's ground truth, as logs.read_poses returns them


def _gt_poses(log: Path) -> Poses:
    from riotlog.lake import logs
    from riotlog.schemas import names

    return logs.read_poses(logs.open_bulk(log), names.TOPIC_GT_POSE)


def _write_version(log: Path, version: str, poses: Poses | None = None) -> None:
    """An estimate version of ``log``: its ground truth (``poses``, read if not given) moved
    by a metre, as infer writes it."""
    from riotlog.lake import logs

    t, pos, quat = _gt_poses(log) if poses is None else poses
    logs.write_estimates(log, version, t, pos + 1.0, quat, {"made_by": "riotlog bench logs"},
                         gt=pos)


def _read_bulk(log: Path) -> int:
    from riotlog.lake import channels as enc
    from riotlog.lake import logs
    from riotlog.schemas import names

    b = logs.open_bulk(log)
    got = b.topics_messages([names.TOPIC_IMU, names.TOPIC_GT_POSE])
    cols = enc.decode_imu(*got[names.TOPIC_IMU], log)
    _, pos, _ = logs.read_poses(b, names.TOPIC_GT_POSE, got[names.TOPIC_GT_POSE])
    return cols["gyro"].shape[0] + pos.shape[0]


def _read_mcap(log: Path) -> int:
    from mcap.reader import make_reader

    from riotlog.schemas import names

    t, data = [], []
    with open(log, "rb") as f:
        for _, _, m in make_reader(f, validate_crcs=True).iter_messages(
                topics=[names.TOPIC_IMU, names.TOPIC_GT_POSE], log_time_order=False):
            t.append(m.log_time)
            data.append(m.data)
    return len(data)


def bench_logs(root: Path | None = None, sequences: int = 8, repeats: int = DEFAULT_REPEATS,
               minutes: float = SYNTH_MINUTES) -> dict:
    from riotlog.app import estimators
    from riotlog.ingest import pipeline

    with tempfile.TemporaryDirectory(prefix="riotlog-bench-logs-") as tmp:
        tmp = Path(tmp)
        src, data = _sources(root, sequences, tmp, minutes)
        lake, lake_b = tmp / "lake", tmp / "lake-ingest"
        pipeline.ingest(src, lake, jobs=1)
        paths = sorted((lake / "logs").glob("*.mcap"))
        poses = [_gt_poses(p) for p in paths]
        for k in range(HELD_VERSIONS):
            for p, got in zip(paths, poses):
                _write_version(p, f"held-{k}", got)
        samples = samples_of(paths)
        source_bytes = sum(f.stat().st_size for f in src.rglob("*.csv"))
        counts = [_read_bulk(p) for p in paths]
        assert counts == [_read_mcap(p) for p in paths], "the two readers disagree on counts"
        def bulk() -> float:
            return median_of(BULK_READS, lambda: [_read_bulk(p) for p in paths] and None)

        read = interleaved({"bulk": bulk,
                            "mcap": lambda: [_read_mcap(p) for p in paths] and None}, repeats)
        write = interleaved({
            "write": lambda: [_write_version(p, BENCH_VERSION, got)
                              for p, got in zip(paths, poses)] and None,
            "infer": lambda: estimators.infer("stationary", lake, log_paths=paths,
                                              log=None) and None,
            "ingest": lambda: pipeline.ingest(src, lake_b, jobs=1, force=True) and None},
            repeats)
        size = sum(p.stat().st_size for p in paths)
    r = summarise(read, "mcap", "bulk")
    w = summarise(write, "write", "ingest")
    i = summarise(write, "infer", "ingest")
    return {
        "data": data, "sequences": len(paths), "samples": samples, "repeats": repeats,
        "source_bytes_per_sample": round(source_bytes / samples, 1),
        "log_mb_with_versions": round(size / 2**20, 1), "held_versions": HELD_VERSIONS,
        "read_messages": int(sum(counts)),
        "read": r, "read_speedup": round(r["mcap_s"] / r["bulk_s"], 2),
        "target_read_speedup": TARGET_READ_SPEEDUP,
        "write": w, "write_ratio": round(w["write_s"] / w["ingest_s"], 3),
        "target_write_ratio": TARGET_WRITE_RATIO,
        "infer": i, "infer_ratio": round(i["infer_s"] / i["ingest_s"], 3),
        "target_infer_ratio": TARGET_INFER_RATIO,
    }


def format_logs(r: dict) -> list[str]:
    rd, wr, inf = r["read"], r["write"], r["infer"]
    ok = lambda good: "meets" if good else "MISSES"
    return [
        f"logs: {r['sequences']} {r['data']}, {r['samples']:,} samples "
        f"({r['source_bytes_per_sample']:.0f} CSV bytes a sample), {r['held_versions']} "
        f"versions held ({r['log_mb_with_versions']} MB), {r['repeats']} interleaved repeats, "
        "medians (spread = (max - min) / median)",
        f"  read /imu + /gt/pose, {r['read_messages']:,} messages:",
        f"    bulk reader, decoded   {rd['bulk_s']:8.3f} s  (spread {rd['bulk_spread']:.2f})",
        f"    mcap reader, bytes     {rd['mcap_s']:8.3f} s  (spread {rd['mcap_spread']:.2f})",
        f"    speedup {r['read_speedup']:.1f}x  ({ok(r['read_speedup'] >= TARGET_READ_SPEEDUP)} "
        f"the target >= {TARGET_READ_SPEEDUP:g}x)",
        "  write one more version into every log (its positions in memory) / the floor, "
        "ingesting the same sequences (--jobs 1):",
        f"    write version          {wr['write_s']:8.3f} s  (spread {wr['write_spread']:.2f})",
        f"    ingest                 {wr['ingest_s']:8.3f} s  (spread {wr['ingest_spread']:.2f})",
        f"    ratio {r['write_ratio']:.3f}  (per round: median {wr['pair_ratio_median']:.3f}, "
        f"spread {wr['pair_ratio_spread']:.2f}; {ok(r['write_ratio'] <= TARGET_WRITE_RATIO)} "
        f"the target <= {TARGET_WRITE_RATIO:g})",
        f"  riotlog infer stationary --log (every log, {r['held_versions'] + 1} versions held) "
        "/ the same ingest:",
        f"    infer stationary       {inf['infer_s']:8.3f} s  (spread {inf['infer_spread']:.2f})",
        f"    ratio {r['infer_ratio']:.3f}  (per round: median {inf['pair_ratio_median']:.3f}, "
        f"spread {inf['pair_ratio_spread']:.2f}; {ok(r['infer_ratio'] <= TARGET_INFER_RATIO)} "
        f"the target <= {TARGET_INFER_RATIO:g})",
    ]


def samples_of(paths: list[Path]) -> int:
    """IMU samples in the logs, from their summaries."""
    from riotlog.lake import logs
    from riotlog.schemas import names

    total = 0
    for p in paths:
        b = logs.open_bulk(p)
        cid = b.channel_id(names.TOPIC_IMU)
        total += b.summary.statistics.channel_message_counts.get(cid, 0) if cid else 0
    return total


# --- replay --------------------------------------------------------------------------------------
REPLAY_VERSIONS = 4
CLIENT_TIMEOUT_S = 120.0


class _Client:
    """A foxglove.sdk.v1 WebSocket client on a plain socket, subscribed to every channel,
    counting the messages it gets: frames are parsed from large reads, so that the client
    keeps up with the server (a per-frame client library would measure itself)."""

    def __init__(self, url: str, n_channels: int) -> None:
        import base64
        import json
        import os
        import socket

        from riotlog.schemas import names

        host, port = url.removeprefix("ws://").rsplit(":", 1)
        self.sock = socket.create_connection((host.strip("[]"), int(port)),
                                             timeout=CLIENT_TIMEOUT_S)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           f"Sec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {names.WS_SUBPROTOCOL}\r\n\r\n").encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self._read()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise RuntimeError(f"{url}: the server refused the WebSocket upgrade")
        channels: dict[int, str] = {}
        while len(channels) < n_channels:
            for op, payload in self._frames():
                if op == 1:
                    m = json.loads(payload)
                    if m["op"] == "advertise":
                        channels.update({c["id"]: c["topic"] for c in m["channels"]})
        sub = json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": cid} for i, cid in enumerate(sorted(channels), start=1)]})
        self._send_text(sub.encode())

    def _read(self) -> bytes:
        data = self.sock.recv(1 << 20)
        if not data:
            raise RuntimeError("the server closed the connection")
        return data

    def _send_text(self, payload: bytes) -> None:
        n = len(payload)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                bytes([0x80 | 126]) + n.to_bytes(2, "big") if n < 1 << 16 else
                                bytes([0x80 | 127]) + n.to_bytes(8, "big"))
        self.sock.sendall(head + b"\0\0\0\0" + payload)  # a zero mask leaves the bytes as they are

    def _frames(self):
        """The complete frames in the buffer, reading more until there is one: (opcode, payload)."""
        while True:
            buf = self.buf
            pos, end = 0, len(buf)
            out = []
            while end - pos >= 2:
                n = buf[pos + 1] & 0x7F
                head = 2
                if n == 126:
                    if end - pos < 4:
                        break
                    n, head = int.from_bytes(buf[pos + 2:pos + 4], "big"), 4
                elif n == 127:
                    if end - pos < 10:
                        break
                    n, head = int.from_bytes(buf[pos + 2:pos + 10], "big"), 10
                if end - pos < head + n:
                    break
                out.append((buf[pos] & 0x0F, buf[pos + head:pos + head + n]))
                pos += head + n
            self.buf = buf[pos:]
            if out:
                return out
            self.buf += self._read()

    def receive(self, count: int, what: str) -> float:
        """Wall seconds from the first message to the ``count``-th."""
        from riotlog.errors import RiotlogError

        first = None
        got = 0
        try:
            while got < count:
                for op, payload in self._frames():
                    if op == 2 and payload[:1] == b"\x01":  # MessageData
                        if first is None:
                            first = time.perf_counter()
                        got += 1
        except (TimeoutError, OSError, RuntimeError) as e:
            raise RiotlogError(f"replay benchmark, {what}: the client got {got:,} of {count:,} messages "
                               f"({e or type(e).__name__})") from e
        return time.perf_counter() - first

    def close(self) -> None:
        try:
            self.sock.sendall(b"\x88\x80\0\0\0\0")  # a close frame, masked, no body
        except OSError:
            pass
        self.sock.close()


def _replay_once(log: Path, count: int, n_channels: int) -> float:
    import threading

    from riotlog.view import replay

    ready: list = []
    stop = threading.Event()
    errors: list[BaseException] = []

    def run() -> None:
        try:
            replay.serve([log], port=0, on_ready=ready.append, stop_event=stop, unpaced=True)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)
            ready.append(None)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    while not ready:
        time.sleep(0.01)
    if errors:
        raise errors[0]
    client = _Client(str(ready[0]), n_channels)
    try:
        return client.receive(count, "replay")
    finally:
        client.close()
        stop.set()
        th.join()


def _sdk_floor_once(log: Path, count: int, n_channels: int) -> float:
    """The same messages logged by a bare loop on the same SDK server and channels."""
    import threading

    import foxglove
    from foxglove.websocket import ServerListener

    from riotlog.view import replay

    opened = replay._open_log(log)
    context = foxglove.Context()
    replay._advertise([opened], context)
    timeline = replay._Timeline([opened])
    subscribed = threading.Event()
    subscriptions: list = []

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscriptions.append(channel)
            if len(subscriptions) == n_channels:  # the client subscribes to them all at once
                subscribed.set()

    server = foxglove.start_server(name="floor", port=0, context=context,
                                   server_listener=Listener(),
                                   message_backlog_size=max(replay.MESSAGE_BACKLOG,
                                                            len(timeline)))
    done = threading.Event()

    def send() -> None:
        subscribed.wait()
        for ch, data, t in zip(timeline.channels, timeline.payloads, timeline.time_list):
            ch.log(data, log_time=t)
        done.set()

    th = threading.Thread(target=send, daemon=True)
    th.start()
    client = _Client(f"ws://127.0.0.1:{server.port}", n_channels)
    try:
        return client.receive(count, "SDK floor")
    finally:
        client.close()
        th.join()
        server.stop()


def bench_replay(root: Path | None = None, repeats: int = DEFAULT_REPEATS,
                 minutes: float = SYNTH_MINUTES) -> dict:
    from riotlog.ingest import pipeline
    from riotlog.lake import logs

    with tempfile.TemporaryDirectory(prefix="riotlog-bench-replay-") as tmp:
        tmp = Path(tmp)
        src, _ = _sources(root, 1, tmp, minutes)
        lake = tmp / "lake"
        pipeline.ingest(src, lake, jobs=1)
        log = next((lake / "logs").glob("*.mcap"))
        for k in range(REPLAY_VERSIONS):
            _write_version(log, f"v{k}")
        info = logs.info(log)
        count, n_channels = info.messages, len(info.channels)
        duration = (info.end_ns - info.start_ns) / 1e9
        times = interleaved({"replay": lambda: _replay_once(log, count, n_channels),
                             "sdk_floor": lambda: _sdk_floor_once(log, count, n_channels)},
                            repeats)
    s = summarise(times, "replay", "sdk_floor")
    return {"log_seconds": round(duration, 2), "messages": count, "channels": n_channels,
            "versions": REPLAY_VERSIONS, "repeats": repeats,
            "realtime_factor": round(duration / s["replay_s"], 1),
            "messages_per_s": round(count / s["replay_s"]),
            "floor_realtime_factor": round(duration / s["sdk_floor_s"], 1),
            "floor_messages_per_s": round(count / s["sdk_floor_s"]),
            "ratio": round(s["replay_s"] / s["sdk_floor_s"], 3),
            "target_realtime_factor": TARGET_REALTIME_FACTOR, **s}


def format_replay(r: dict) -> list[str]:
    ok = "meets" if r["realtime_factor"] >= TARGET_REALTIME_FACTOR else "MISSES"
    return [
        f"replay of a {r['log_seconds']:.0f} s log with {r['versions']} versions "
        f"({r['messages']:,} messages, {r['channels']} channels), unpaced, one client "
        f"subscribed to every channel; {r['repeats']} interleaved repeats, medians",
        f"  replay     {r['replay_s']:7.3f} s  (spread {r['replay_spread']:.2f})  "
        f"{r['messages_per_s']:>9,} messages/s  {r['realtime_factor']:6.1f}x real time",
        f"  SDK floor  {r['sdk_floor_s']:7.3f} s  (spread {r['sdk_floor_spread']:.2f})  "
        f"{r['floor_messages_per_s']:>9,} messages/s  {r['floor_realtime_factor']:6.1f}x "
        "(a bare loop of log calls, same server, channels and client)",
        f"  ratio replay/floor {r['ratio']:.2f}; {ok} the target >= "
        f"{TARGET_REALTIME_FACTOR:g}x real time",
    ]
