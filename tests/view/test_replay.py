"""riotlog.view.replay, live: a WebSocket client speaking foxglove.sdk.v1 gets every message of
the logs, decoded with the advertised schemas, in log-time order, and can pause, seek and
change the speed."""

from __future__ import annotations

import base64
import json
import signal
import socket
import struct
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from websockets.sync.client import connect

from riotlog.lake import logs
from riotlog.view import replay
from riotlog.errors import RiotlogError
from riotlog.ingest import pipeline
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from tests.helpers.raw import write_pair

#: unix time of the handheld log's first sample: its file dates it 1.4955e+11 x 10 ms
#: (2017-05-23T00:40Z, +-14 h), so the log starts at that day's midnight, UTC
T0 = 1_495_497_600 * 10**9
T0_B = 1_501_027_200 * 10**9  # the pocket log's: 1.5011e+11 x 10 ms (2017-07-26T20:13Z), its day

N = 600  # samples a sequence: 6 s of log time
FAST = 100.0  # replay speed of the tests that read a whole log: 60 ms a pass
TIMEOUT_S = 20

# binary opcodes of the foxglove.sdk.v1 protocol
OP_MESSAGE_DATA = 1  # server: u32 subscription id, u64 log time, payload
OP_TIME = 2  # server: u64 time
OP_PLAYBACK_STATE = 5  # server: u8 status, u64 time, f32 speed, u8 did_seek, u32 len, request id
OP_PLAYBACK_CONTROL = 3  # client: u8 command, f32 speed, u8 had_seek, u64 seek time, u32 len, id
PLAYING, PAUSED, ENDED = 0, 1, 3
PLAY, PAUSE = 0, 1


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("replay")
    write_pair(base / "root", "handheld/data1", 1, n=N, seed=1)
    write_pair(base / "root", "pocket/data1", 1, n=N - 100, seed=2)
    # recorded on another day (column 0: unix time in 10 ms units): its log starts later
    for name in ("imu1.csv", "vi1.csv"):
        f = base / "root" / "pocket" / "data1" / "syn" / name
        f.write_text(f.read_text().replace("1.4955e+11", "1.5011e+11"))
    pipeline.ingest(base / "root", base / "lake")
    path = base / "lake" / "logs" / "handheld-data1-1.mcap"
    t, gt, q = logs.decode_poses(logs.read_all(path).topic(names.TOPIC_GT_POSE))
    logs.write_estimates(logs.read_all(path), "model-1", t, gt + 0.5, q, {"run": "test"}, gt=gt)
    return base / "lake"


@pytest.fixture(scope="module")
def log_a(lake: Path) -> Path:
    return lake / "logs" / "handheld-data1-1.mcap"


@pytest.fixture(scope="module")
def log_b(lake: Path) -> Path:
    return lake / "logs" / "pocket-data1-1.mcap"


# --- a server in a thread, a client ------------------------------------------------------------
class Replay:
    """``serve`` in a background thread; leaving the ``with`` block stops it and checks that
    the thread ended."""

    def __init__(self, paths: list[Path], **kwargs) -> None:
        self.ready: list[replay.Ready] = []
        self.stop_event = threading.Event()
        self.error: BaseException | None = None
        started = threading.Event()  # the server listens, or serve has returned

        def on_ready(ready: replay.Ready) -> None:
            self.ready.append(ready)
            started.set()

        def run() -> None:
            try:
                replay.serve(paths, port=0, on_ready=on_ready, stop_event=self.stop_event,
                             **kwargs)
            except BaseException as e:  # reported by the test, not lost in the thread
                self.error = e
            finally:
                started.set()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        started.wait(TIMEOUT_S)
        if self.error is not None:
            raise self.error
        assert self.ready, "the server did not start"

    @property
    def url(self) -> str:
        return self.ready[0].url

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1])

    def __enter__(self) -> Replay:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop_event.set()
        self.thread.join(TIMEOUT_S)
        if exc_type is None:
            assert not self.thread.is_alive(), "serve did not return after stop_event"
            assert self.error is None, self.error


def _released(port: int, timeout: float = 5.0) -> bool:
    """Whether nothing listens on ``port`` any more, within ``timeout`` seconds (the server
    closes its socket on its own threads)."""
    deadline = time.monotonic() + timeout
    while True:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # connections in TIME_WAIT
            try:
                s.bind(("127.0.0.1", port))
                return True
            except OSError:
                if time.monotonic() > deadline:
                    return False
        time.sleep(0.05)


@contextmanager
def client(url: str, n_channels: int) -> Iterator[Client]:
    """A client connected to ``url`` once it has seen ``n_channels`` channels advertised."""
    with connect(url, subprotocols=[names.WS_SUBPROTOCOL], max_size=None, max_queue=None,
                 open_timeout=TIMEOUT_S) as ws:
        yield Client(ws, n_channels)


class Client:
    """A foxglove.sdk.v1 client: server info, advertised channels, subscriptions."""

    def __init__(self, ws, n_channels: int) -> None:
        self.ws = ws
        self.info = json.loads(self.ws.recv(timeout=TIMEOUT_S))
        assert self.info["op"] == "serverInfo"
        self.sessions = [self.info["sessionId"]]
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        while len(self.channels) < n_channels:
            m = json.loads(self.ws.recv(timeout=TIMEOUT_S))
            if m["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in m["channels"]})
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time, payload)
        self.times: list[int] = []
        self.states: list[tuple[int, int, float, bool, str]] = []

    def subscribe(self, topics: list[str]) -> None:
        subs = [{"id": i, "channelId": self.channels[t]["id"]}
                for i, t in enumerate(topics, start=len(self.subscriptions) + 1)]
        self.subscriptions.update({s["id"]: t for s, t in zip(subs, topics)})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def control(self, command: int, speed: float, seek_ns: int | None, request_id: str) -> None:
        rid = request_id.encode()
        self.ws.send(struct.pack("<BBfBQI", OP_PLAYBACK_CONTROL, command, speed,
                                 seek_ns is not None, seek_ns or 0, len(rid)) + rid)

    def read(self, until, timeout: float = TIMEOUT_S) -> None:
        """Read frames until ``until(self)`` holds; fails after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not until(self):
            left = deadline - time.monotonic()
            assert left > 0, f"timed out: {len(self.messages)} messages, states {self.states}"
            try:
                self._take(self.ws.recv(timeout=left))
            except TimeoutError:
                pass

    def answer(self, request_id: str) -> tuple[int, int, float, bool, str] | None:
        """The playback state that answered the request ``request_id``, once it came."""
        return next((s for s in self.states if s[4] == request_id), None)

    def _take(self, frame: bytes | str) -> None:
        if isinstance(frame, str):
            m = json.loads(frame)
            if m["op"] == "serverInfo":  # a new session
                self.sessions.append(m["sessionId"])
            return
        op = frame[0]
        if op == OP_MESSAGE_DATA:
            sid, t = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((self.subscriptions[sid], t, frame[13:]))
        elif op == OP_TIME:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif op == OP_PLAYBACK_STATE:
            status, t, speed, did_seek, n = struct.unpack_from("<BQfBI", frame, 1)
            self.states.append((status, t, speed, bool(did_seek), frame[19:19 + n].decode()))

    def of(self, topic: str) -> list[tuple[str, int, bytes]]:
        return [m for m in self.messages if m[0] == topic]

    def decoder(self, topic: str):
        c = self.channels[topic]
        assert c["encoding"] == names.ENCODING_PROTOBUF
        assert c["schemaEncoding"] == names.ENCODING_PROTOBUF
        return ch.decoder(c["schemaName"], base64.b64decode(c["schema"]))


def _topics(path: Path) -> list[str]:
    return [c.topic for c in logs.info(path).channels]


def _counts(path: Path) -> dict[str, int]:
    return {c.topic: c.messages for c in logs.info(path).channels}


class Steps:
    """Counts the steps of the replay loop (``_Player.step``), so that a test can wait for
    the loop to have run rather than for a time."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.n = 0
        self.changed = threading.Condition()
        step = replay._Player.step

        def counted(player) -> float:
            try:
                return step(player)
            finally:
                with self.changed:
                    self.n += 1
                    self.changed.notify_all()

        monkeypatch.setattr(replay._Player, "step", counted)

    def wait(self, k: int) -> None:
        """Until ``k`` more steps have ended (``k`` = 2: a whole step ran after the call);
        fails after TIMEOUT_S."""
        with self.changed:
            target = self.n + k
            assert self.changed.wait_for(lambda: self.n >= target, TIMEOUT_S), "no step"


# --- one log ---------------------------------------------------------------------------------
def test_a_client_gets_every_pose_in_log_time_order_with_the_advertised_schema(log_a):
    want_t, want_pos, want_quat = logs.decode_poses(logs.read_all(log_a).topic(names.TOPIC_GT_POSE))
    with Replay([log_a], speed=FAST) as r:
        ready = r.ready[0]
        assert ready.url.startswith("ws://127.0.0.1:") and str(ready) == ready.url
        assert ready.app_url and "ds=foxglove-websocket" in ready.app_url
        assert any("Lichtblick" in line for line in ready.lines())
        # a single log keeps its own time: its recording's
        assert want_t[0] == T0
        assert (ready.start_ns, ready.end_ns) == (T0, T0 + (N - 1) * names.SYN_PERIOD_NS)
        with client(r.url, len(_topics(log_a))) as c:
            assert {"time", "playbackControl"} <= set(c.info["capabilities"])
            assert sorted(c.channels) == sorted(_topics(log_a))
            pose = c.channels[names.TOPIC_GT_POSE]
            assert pose["schemaName"] == names.SCHEMA_POSE
            c.subscribe([names.TOPIC_GT_POSE])
            c.read(lambda c: len(c.messages) >= N and c.times and c.times[-1] == ready.end_ns)
            decode = c.decoder(names.TOPIC_GT_POSE)
            got_t = np.array([t for _, t, _ in c.messages], dtype=np.int64)
            np.testing.assert_array_equal(got_t, want_t)  # every pose once, in log-time order
            msgs = [decode(p) for _, _, p in c.messages]
            pos = np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                            for m in msgs])
            quat = np.array([(m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y,
                              m.pose.orientation.z) for m in msgs])
            np.testing.assert_array_equal(pos, want_pos)
            np.testing.assert_array_equal(quat, want_quat)
            assert [m.timestamp.ToNanoseconds() for m in msgs] == want_t.tolist()
            # the server's clock follows the log's: it never goes back and stays in its range
            assert c.times and c.times == sorted(c.times)
            assert T0 <= c.times[0] and c.times[-1] == ready.end_ns
            # a client that never asked for playback control gets no playback state unasked
            # (opcode 5, which Lichtblick does not know): the answer to its first request is
            # the first state it gets (states and the clock share one queue to the client,
            # so a state sent at the start or the end would have come before the answer)
            c.control(PAUSE, FAST, None, "first")
            c.read(lambda c: c.answer("first"))
            assert c.states[0][4] == "first", c.states
    assert _released(r.port)


def test_pause_seek_speed_and_play_after_the_end(log_a, monkeypatch):
    steps = Steps(monkeypatch)
    with Replay([log_a], speed=1.0) as r, client(r.url, len(_topics(log_a))) as c:
        c.subscribe([names.TOPIC_GT_POSE])
        c.read(lambda c: len(c.messages) >= 5)  # it starts once a viewer subscribes

        c.control(PAUSE, 1.0, None, "pause-1")
        c.read(lambda c: c.answer("pause-1"))
        status, at, speed, did_seek, _ = c.answer("pause-1")
        assert (status, speed, did_seek) == (PAUSED, 1.0, False)
        steps.wait(2)  # paused for a whole step of the replay loop, or more
        # paused, the playhead stands still: a later request finds it where the pause left it
        c.control(PAUSE, 1.0, None, "pause-2")
        c.read(lambda c: c.answer("pause-2"))
        assert c.answer("pause-2")[:4] == (PAUSED, at, 1.0, False)

        seek = T0 + 2 * names.NS_PER_S
        c.control(PLAY, 20.0, seek, "seek-1")
        c.read(lambda c: c.answer("seek-1"))
        assert c.answer("seek-1")[:4] == (PLAYING, seek, 20.0, True)
        # the messages come in the order they were sent: every one before the seek's first
        # was sent before the pause (its log time is not past the paused playhead)
        c.read(lambda c: any(t >= seek for _, t, _ in c.messages))
        n = next(i for i, (_, t, _) in enumerate(c.messages) if t >= seek)
        assert max(t for _, t, _ in c.messages[:n]) <= at, "messages were sent while paused"
        c.read(lambda c: len(c.messages) > n + 10)
        after = [t for _, t, _ in c.messages[n:]]
        assert after[0] == seek and after == sorted(after)

        # 4 s of log at 20x: the end comes within a second; Play then starts over
        end = r.ready[0].end_ns
        c.read(lambda c: c.states[-1][0] == ENDED and c.messages[-1][1] == end)
        n = len(c.messages)
        c.control(PLAY, FAST, None, "again")
        c.read(lambda c: any(s[4] == "again" for s in c.states) and len(c.messages) > n)
        assert next(s for s in c.states if s[4] == "again")[:4] == (PLAYING, T0, FAST, True)
        assert c.messages[n][1] == T0


def test_loop_starts_again_from_the_beginning(log_a, monkeypatch):
    # playback would start at once after a subscription, at the replay loop's next step
    monkeypatch.setattr(replay, "SUBSCRIBE_SETTLE_S", 0.0)
    steps = Steps(monkeypatch)
    with Replay([log_a], speed=FAST, loop=True) as r, client(r.url, len(_topics(log_a))) as c:
        c.control(PAUSE, FAST, None, "hold")  # so that the server announces the loop
        c.read(lambda c: c.answer("hold"))
        c.subscribe([names.TOPIC_GT_POSE])
        c.control(PAUSE, FAST, None, "subscribed")  # answered once the subscription is in
        c.read(lambda c: c.answer("subscribed"))
        steps.wait(2)  # a whole step of the replay loop after the subscription
        # a viewer's command overrides the start on subscription: it did not play
        c.control(PLAY, FAST, None, "play")
        c.read(lambda c: c.answer("play"))
        assert [s[4] for s in c.states] == ["hold", "subscribed", "play"], c.states
        c.read(lambda c: len(c.messages) >= 2 * N + 10)
        t = [t for _, t, _ in c.messages]
        assert t[N:2 * N] == t[:N] and t[0] == T0
        assert any(s[0] == PLAYING and s[3] for s in c.states)  # the wrap-around is a seek
        # and a new session, so that viewers without playback control reset too
        assert len(c.sessions) >= 2 and c.sessions[1] != c.sessions[0]
        assert not any(s[0] == ENDED for s in c.states)


# --- several logs --------------------------------------------------------------------------------
def test_two_logs_merge_into_one_timeline_with_prefixed_topics_and_frames(log_a, log_b):
    seq = {log_a: "handheld-data1-1", log_b: "pocket-data1-1"}
    want = {f"/{seq[p]}{t}": n for p in (log_a, log_b) for t, n in _counts(p).items()}
    with Replay([log_a, log_b], speed=FAST) as r:
        assert sorted(r.ready[0].topics) == sorted(want)
        # both start where the earlier starts; the timeline ends with the longer of the two
        assert r.ready[0].start_ns == T0
        assert r.ready[0].end_ns == T0 + (N - 1) * names.SYN_PERIOD_NS
        with client(r.url, len(want)) as c:
            assert sorted(c.channels) == sorted(want)
            c.subscribe(sorted(want))
            c.read(lambda c: len(c.messages) >= sum(want.values()))
            assert len(c.messages) == sum(want.values())
            got = {}
            for topic, _, _ in c.messages:
                got[topic] = got.get(topic, 0) + 1
            assert got == want
            times = [t for _, t, _ in c.messages]
            assert times == sorted(times)  # one timeline: both sequences interleaved
            first_b = next(i for i, m in enumerate(c.messages) if m[0].startswith("/pocket"))
            assert first_b < 20  # b starts with a, not 5.6 million seconds after it
            # b's times and its messages' timestamps moved by the same offset
            for topic in (f"/{seq[log_b]}{names.TOPIC_GT_POSE}", f"/{seq[log_b]}{names.TOPIC_TF}",
                          f"/{seq[log_b]}{names.TOPIC_IMU}"):
                decode = c.decoder(topic)
                got = [(t, decode(d).timestamp.ToNanoseconds()) for _, t, d in c.of(topic)]
                assert got and all(t == stamp for t, stamp in got)
            want_b, _, _ = logs.decode_poses(logs.read_all(log_b).topic(names.TOPIC_GT_POSE))
            assert want_b[0] == T0_B
            np.testing.assert_array_equal(
                [t for _, t, _ in c.of(f"/{seq[log_b]}{names.TOPIC_GT_POSE}")], want_b - T0_B + T0)
            # each sequence's pose is its own, each transform names its sequence's frame
            for p in (log_a, log_b):
                topic = f"/{seq[p]}{names.TOPIC_GT_POSE}"
                decode = c.decoder(topic)
                _, want_pos, _ = logs.decode_poses(logs.read_all(p).topic(names.TOPIC_GT_POSE))
                pos = np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                                for m in (decode(d) for _, _, d in c.of(topic))])
                np.testing.assert_array_equal(pos, want_pos)
                tf = f"/{seq[p]}{names.TOPIC_TF}"
                decode_tf = c.decoder(tf)
                frames = {(m.parent_frame_id, m.child_frame_id)
                          for m in (decode_tf(d) for _, _, d in c.of(tf))}
                assert frames == {(names.FRAME_WORLD, f"{seq[p]}/{names.FRAME_GT}")}
            est_tf = f"/{seq[log_a]}{names.topic_est_tf('model-1')}"
            decode_tf = c.decoder(est_tf)
            assert {decode_tf(d).child_frame_id for _, _, d in c.of(est_tf)} == {
                f"{seq[log_a]}/{names.frame_est('model-1')}"}


def test_the_same_log_twice_gets_two_names(log_b):
    with Replay([log_b, log_b], speed=FAST) as r:
        prefixes = {t.split("/")[1] for t in r.ready[0].topics}
        assert prefixes == {"pocket-data1-1", "pocket-data1-1-2"}


# --- stopping and bad input --------------------------------------------------------------------
def test_ctrl_c_stops_the_server_cleanly(log_a):
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("Ctrl-C interrupts the main thread, and this test does not run in it")
    ready: list[replay.Ready] = []
    listening = threading.Event()
    main = threading.main_thread().ident

    def on_ready(r: replay.Ready) -> None:
        ready.append(r)
        listening.set()

    def interrupt() -> None:
        # not before the server listens (the interrupt would land outside serve): if it never
        # does, serve has failed and the test with it
        if listening.wait(TIMEOUT_S):
            # what Ctrl-C does: a real SIGINT, which also wakes the main thread where it waits
            # (interrupt_main only flags it, unseen until a wait ends: the log may be over)
            signal.pthread_kill(main, signal.SIGINT)

    # Python's own handler, as a command line has it (a pytest-xdist worker ignores SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        threading.Thread(target=interrupt, daemon=True).start()
        replay.serve([log_a], speed=FAST, port=0, on_ready=on_ready)  # returns, no exception
    finally:
        signal.signal(signal.SIGINT, previous)
    assert _released(int(ready[0].url.rsplit(":", 1)[1]))


def test_a_port_in_use_is_one_line(log_a):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(RiotlogError) as e:
            replay.serve([log_a], port=port, on_ready=pytest.fail)
    msg = str(e.value)
    assert "\n" not in msg and f"127.0.0.1:{port}" in msg and "in use" in msg


def _flip_chunk_byte(good: Path, bad: Path) -> None:
    from mcap.reader import make_reader

    with open(good, "rb") as f:
        ci = make_reader(f).get_summary().chunk_indexes[-1]
    data = bytearray(good.read_bytes())
    data[ci.chunk_start_offset + ci.chunk_length // 2] ^= 0xFF
    bad.write_bytes(bytes(data))


BAD_LOGS = {
    "missing": (lambda good, bad: None, "no such file"),
    "folder": (lambda good, bad: bad.mkdir(), "not a file"),
    "empty": (lambda good, bad: bad.write_bytes(b""), "not a valid MCAP file"),
    "not-mcap": (lambda good, bad: bad.write_bytes(b"imu,vicon\n" * 100), "not a valid MCAP file"),
    "truncated": (lambda good, bad: bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2]),
                  "not a valid MCAP file"),
    "flipped-byte": (_flip_chunk_byte, "not a valid MCAP file"),
}


@pytest.mark.parametrize("kind", sorted(BAD_LOGS))
def test_a_bad_log_is_a_one_line_error_before_the_server_starts(log_a, tmp_path, kind):
    make, expected = BAD_LOGS[kind]
    bad = tmp_path / f"{kind}.mcap"
    make(log_a, bad)
    for paths in ([bad], [log_a, bad]):
        with pytest.raises(RiotlogError) as e:
            replay.serve(paths, port=0, on_ready=pytest.fail)
        msg = str(e.value)
        assert "\n" not in msg and str(bad) in msg and expected in msg


def test_bad_arguments(log_a):
    with pytest.raises(RiotlogError, match="no log"):
        replay.serve([], port=0)
    for speed in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(RiotlogError, match="speed"):
            replay.serve([log_a], speed=speed, port=0, on_ready=pytest.fail)


# --- misuse: bounded loops on loopback ---------------------------------------------------------
def _rss_bytes() -> int:
    with open("/proc/self/status") as f:
        kb = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    return kb * 1024


def test_a_client_that_never_reads_neither_stalls_others_nor_grows_the_server(log_a):
    """One client subscribes to every channel and then reads nothing (its receive queue
    of one message full, it stops reading the socket); another, on /tf, keeps receiving at
    the replay's pace, and the server's memory stays bounded while both are connected."""
    n_topics = len(_topics(log_a))
    tf_per_pass = N // (names.SYN_RATE_HZ // names.TF_RATE_HZ)
    speed = 50.0  # a pass of the 6 s log in 120 ms; the stalled client is sent ~30k msgs/s
    with Replay([log_a], speed=speed, loop=True) as r:
        # (its close handshake cannot finish: it reads nothing, so do not wait for it)
        with connect(r.url, subprotocols=[names.WS_SUBPROTOCOL], max_size=None, max_queue=1,
                     open_timeout=TIMEOUT_S, close_timeout=0.1) as stalled_ws:
            stalled = Client(stalled_ws, n_topics)
            stalled.subscribe(list(stalled.channels))  # and never reads again
            with client(r.url, n_topics) as c:
                c.subscribe([names.TOPIC_TF])
                c.read(lambda c: len(c.messages) >= tf_per_pass)  # playing: the baseline
                rss0 = _rss_bytes()
                start, t0 = len(c.messages), time.monotonic()
                c.read(lambda c: len(c.messages) >= start + 10 * tf_per_pass)
                seconds = time.monotonic() - t0
                # ten passes of /tf while the stalled client is sent everything; at the
                # replay's pace they take 1.2 s (a stall would time out the read)
                assert seconds < TIMEOUT_S
                grown = _rss_bytes() - rss0
                assert grown < 64 * 2**20, f"the server grew by {grown / 2**20:.0f} MiB"


def test_twenty_clients_connecting_and_dropping_leave_it_serving(log_a):
    n_topics = len(_topics(log_a))
    with Replay([log_a], speed=FAST, loop=True) as r:
        for i in range(20):
            with connect(r.url, subprotocols=[names.WS_SUBPROTOCOL], max_size=None,
                         open_timeout=TIMEOUT_S, close_timeout=0.1) as ws:
                Client(ws, n_topics).subscribe([names.TOPIC_GT_POSE, names.TOPIC_IMU])
                if i % 2:
                    ws.socket.shutdown(socket.SHUT_RDWR)  # dropped, no close handshake
        with client(r.url, n_topics) as c:
            c.subscribe([names.TOPIC_GT_POSE])
            c.read(lambda c: len(c.messages) >= N)
            assert len(c.of(names.TOPIC_GT_POSE)) >= N  # a whole pass, still served
