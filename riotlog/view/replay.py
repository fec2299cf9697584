"""Live replay of logs over a WebSocket, for Foxglove and Lichtblick.

:func:`serve` opens the logs (every chunk CRC-checked first, so a bad file fails before
anything listens), advertises each of their channels with its schema on a foxglove-sdk
WebSocket server and streams the messages in log-time order, paced by their log time
(nanoseconds) at ``speed`` times real time. Each log is read whole when it is opened, through
the bulk reader (every chunk decompressed and CRC-checked), and its messages are merged into
one timeline of ready-to-send bytes, so that playing is a loop of ``log`` calls; each message
goes out with its own log time, and the server's clock (the Time capability) follows the
playhead, so a viewer shows the log's time.

Several logs make one timeline, merged by log time. A riotlog log's time is its recording's
unix time, so logs of different recordings lie days apart: with more than one log, each is
shifted to start where the earliest starts (its log times and the ``timestamp`` of each of
its messages, by the same offset), and the sequences play side by side from their starts.
A single log keeps its own time. Their topics would collide, so with more than one log every
topic is prefixed with the log's sequence id (``/handheld-data1-1/gt/pose``; the id comes
from the log's ``riotlog.sequence`` metadata record, or else the file name), and so is
the child frame of every ``foxglove.FrameTransform`` (``handheld-data1-1/phone_gt``), so that
each sequence keeps its own frames under the shared ``world``. A single log keeps its
topics and frames as they are.

Playback:

- The replay waits, paused, for the first viewer to subscribe to channels, then plays
  (once its request's subscriptions have all arrived): nothing is streamed before anyone
  listens, and no channel a viewer asked for at once misses the start.
- No message is dropped for a slow viewer: the server queues up to a whole timeline for it.
- The server offers the PlaybackControl capability over the logs' time range: play,
  pause, seek and speed from the Foxglove app act on the replay, and the server answers
  each request with its playback state. Once a viewer has sent such a request, the
  server also announces the changes it makes itself (the end, a loop); before, it sends
  no playback state unasked. Lichtblick has no playback control for a WebSocket source
  (it reports a playback state as an unknown opcode): it follows the server's clock.
- At the end, ``loop`` starts again from the beginning, as a new session of the server
  (viewers reset their clock and clear their panels). Otherwise the state is Ended and
  the server keeps serving until it is stopped; a Play request after the end starts over.

Each client has its own queue, as long as the whole timeline (at least
:data:`MESSAGE_BACKLOG` messages): a fast replay loses no message to a viewer that falls
behind, and one that stops reading slows no other client and holds at most that much;
clients may come and go.

:func:`serve` returns when ``stop_event`` is set (False) or on Ctrl-C (KeyboardInterrupt:
True), after stopping the server.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from riotlog.errors import RiotlogError
from riotlog.mcap import bulkread
from riotlog.schemas import names

#: playback speeds a viewer may ask for are clamped to this range (factor of real time)
MIN_SPEED = 0.01
MAX_SPEED = 1000.0
#: longest sleep between two steps: control requests and ``stop_event`` take effect within it
MAX_SLEEP_S = 0.05
#: most messages logged in one step, so control requests get the lock between steps
MAX_BATCH = 512
#: the server's clock is broadcast at most this often (wall-clock seconds)
TIME_BROADCAST_S = 1 / 60
#: messages the server queues for a viewer before it drops the oldest, at least: the server
#: queues as many as the logs hold (the SDK's default of 1024 drops messages whenever a viewer
#: falls a few milliseconds behind a fast replay)
MESSAGE_BACKLOG = 1 << 17
#: a viewer subscribes to many channels in one request, one ``on_subscribe`` call each:
#: playback starts when this long (s) has passed without another, so that no channel of the
#: request misses the first messages
SUBSCRIBE_SETTLE_S = 0.1


@dataclass(frozen=True)
class Ready:
    """What :func:`serve` passes to ``on_ready`` once the server listens.

    ``str(ready)`` is the WebSocket URL; :meth:`lines` says how to open it in a viewer.
    """

    url: str  #: ws://host:port, the URL a viewer connects to
    app_url: str | None  #: the Foxglove web app opened on this server, if the SDK gives one
    logs: tuple[Path, ...]
    topics: tuple[str, ...]
    start_ns: int  #: log time of the first message, nanoseconds
    end_ns: int  #: log time of the last message, nanoseconds
    speed: float
    loop: bool

    def __str__(self) -> str:
        return self.url

    def lines(self) -> list[str]:
        what = self.logs[0].name if len(self.logs) == 1 else f"{len(self.logs)} logs"
        seconds = (self.end_ns - self.start_ns) / names.NS_PER_S
        out = [
            f"replaying {what} ({seconds:.2f} s, {len(self.topics)} channels) at {self.speed:g}x"
            f"{', looping' if self.loop else ''} on {self.url}",
        ]
        if self.app_url:
            out.append(f"Foxglove: {self.app_url}")
        out += [
            ("Lichtblick (a release from December 2025 on): Open connection > "
             f"Foxglove WebSocket > {self.url}"),
            "playback starts when a viewer subscribes; Ctrl-C stops the server",
        ]
        return out


# --- opening logs ----------------------------------------------------------------------------
@dataclass
class _Log:
    """One open log, its name on the server, its channels there, its time range."""

    log: bulkread.BulkLog
    messages: bulkread.Messages  #: every message, in log-time order
    name: str
    start_ns: int  #: on the server's timeline (the log's own time + offset_ns)
    end_ns: int
    #: added to the log's times and its messages' timestamps on the server (several logs
    #: start together); 0 for a single log
    offset_ns: int = 0
    #: mcap channel id -> (foxglove.Channel, rewrite of the message bytes or None)
    channels: dict[int, tuple[object, Callable[[bytes], bytes] | None]] = field(
        default_factory=dict)

    @property
    def path(self) -> Path:
        return self.log.path

    @property
    def summary(self):  # mcap.records.Summary
        return self.log.summary

    def payloads(self) -> list[bytes]:
        """Each message's bytes as it goes out (rewritten where its channel says so)."""
        out = self.messages.payloads()
        for cid, (_, rewrite) in self.channels.items():
            if rewrite is not None:
                for k in np.flatnonzero(self.messages.channel == cid).tolist():
                    out[k] = rewrite(out[k])
        return out


def _open_log(path: Path) -> _Log:
    """Read ``path`` whole for the replay, every chunk's CRC checked."""
    log = bulkread.open_bulk(Path(path))
    messages = log.messages().in_time_order()
    span = log.time_range()
    if span is None or not len(messages):
        raise RiotlogError(f"{log.path}: no messages to replay")
    name = log.metadata_dict(names.METADATA_SEQUENCE).get(names.SEQUENCE_ID_KEY) or log.path.stem
    return _Log(log, messages, name, span[0], span[1])


def _unique_names(logs: list[_Log]) -> None:
    """Two logs of the same sequence get ``-2``, ``-3`` ... after the id."""
    seen: dict[str, int] = {}
    for log in logs:
        k = seen.get(log.name, 0) + 1
        seen[log.name] = k
        if k > 1:
            log.name = f"{log.name}-{k}"


def _align_starts(logs: list[_Log]) -> None:
    """Shift every log to start where the earliest does (several logs: one timeline)."""
    if len(logs) < 2:
        return
    start = min(log.start_ns for log in logs)
    for log in logs:
        log.offset_ns = start - log.start_ns
        log.start_ns += log.offset_ns
        log.end_ns += log.offset_ns


def _rewriter(schema, prefix: str | None, offset_ns: int) -> Callable[[bytes], bytes] | None:
    """The rewrite of a protobuf channel's messages on the server: its ``timestamp`` moved
    by ``offset_ns``, and for a FrameTransform the child frame prefixed with ``prefix``;
    None where nothing changes."""
    from riotlog.schemas.channels import decoder

    decode = decoder(schema.name, schema.data)
    fields = decode(b"").DESCRIPTOR.fields_by_name
    shift = offset_ns != 0 and "timestamp" in fields
    prefix = prefix if schema.name == names.SCHEMA_TF else None
    if not shift and prefix is None:
        return None

    def rewrite(data: bytes) -> bytes:
        m = decode(data)
        if shift and m.HasField("timestamp"):
            m.timestamp.FromNanoseconds(m.timestamp.ToNanoseconds() + offset_ns)
        if prefix is not None:
            m.child_frame_id = f"{prefix}/{m.child_frame_id}"
        return m.SerializeToString()

    return rewrite


def _advertise(logs: list[_Log], context) -> list[str]:
    """A server channel for every channel of every log; returns the topics."""
    import foxglove

    several = len(logs) > 1
    topics = []
    for log in logs:
        s = log.summary
        for cid, c in sorted(s.channels.items()):
            schema = s.schemas.get(c.schema_id) if c.schema_id else None
            topic = c.topic
            rewrite = None
            if several:
                topic = f"/{log.name}{c.topic if c.topic.startswith('/') else '/' + c.topic}"
                if (schema is not None and c.message_encoding == names.ENCODING_PROTOBUF
                        and schema.encoding == names.ENCODING_PROTOBUF):
                    rewrite = _rewriter(schema, log.name, log.offset_ns)
            fg_schema = (foxglove.Schema(name=schema.name, encoding=schema.encoding,
                                         data=bytes(schema.data))
                         if schema is not None else None)
            channel = foxglove.Channel(topic, schema=fg_schema,
                                       message_encoding=c.message_encoding,
                                       context=context, metadata=dict(c.metadata))
            log.channels[cid] = (channel, rewrite)
            topics.append(topic)
    return topics


# --- the playhead ----------------------------------------------------------------------------
def _clamp_speed(speed: float) -> float:
    if math.isnan(speed):
        return 1.0
    return min(max(speed, MIN_SPEED), MAX_SPEED)


class _Clock:
    """Log time (ns) as a function of the wall clock: runs at ``speed`` or stands still."""

    def __init__(self, log_ns: int, speed: float) -> None:
        self.speed = speed
        self.running = False
        self._log = log_ns
        self._wall = time.monotonic_ns()

    def now(self) -> int:
        if not self.running:
            return self._log
        return self._log + int((time.monotonic_ns() - self._wall) * self.speed)

    def set(self, log_ns: int) -> None:
        self._log, self._wall = log_ns, time.monotonic_ns()

    def run(self, running: bool) -> None:
        self.set(self.now())
        self.running = running

    def set_speed(self, speed: float) -> None:
        self.set(self.now())
        self.speed = speed


class _Timeline:
    """Every message of the logs merged by log time (ties: the first log's first, then file
    order), as parallel lists: log time (ns), server channel, bytes to send."""

    def __init__(self, logs: list[_Log]) -> None:
        times = np.concatenate([log.messages.log_time + log.offset_ns for log in logs])
        order = np.argsort(times, kind="stable")
        self.times = times[order]
        self.time_list: list[int] = self.times.tolist()
        channels: list = []
        payloads: list[bytes] = []
        for log in logs:
            channels += [log.channels[cid][0] for cid in log.messages.channel.tolist()]
            payloads += log.payloads()
        self.channels = [channels[k] for k in order.tolist()]
        self.payloads = [payloads[k] for k in order.tolist()]

    def __len__(self) -> int:
        return len(self.time_list)

    def index_at(self, log_ns: int) -> int:
        """The first message at or after ``log_ns``."""
        return int(np.searchsorted(self.times, log_ns, "left"))

    def due(self, log_ns: float) -> int:
        """The end of the messages at or before ``log_ns``."""
        return int(np.searchsorted(self.times, log_ns, "right"))


class _Player:
    """The merged timeline of the logs and where playback is on it.

    Every method is called with ``lock`` held: the replay loop steps it, the server's
    threads control it.
    """

    def __init__(self, logs: list[_Log], speed: float, loop: bool, unpaced: bool = False) -> None:
        from foxglove.websocket import PlaybackStatus

        self._Status = PlaybackStatus
        self.server = None  #: the WebSocket server, set once it listens
        self.logs = logs
        self.loop = loop
        self.start_ns = min(log.start_ns for log in logs)
        self.end_ns = max(log.end_ns for log in logs)
        self.lock = threading.Lock()
        self.status = PlaybackStatus.Paused
        self.waiting = True  #: paused until the first subscription, no viewer command yet
        #: a viewer has sent a playback control request, so it reads playback states: until
        #: then none is sent unasked (Lichtblick reports each as an unknown opcode)
        self.controlled = False
        self.clock = _Clock(self.start_ns, speed)
        self.unpaced = unpaced  #: every message is due at once (benchmarks)
        self.timeline = _Timeline(logs)
        self._at = 0  #: the next message to send
        self._last_time_wall = -math.inf
        self._rewind(self.start_ns)

    # --- state ---
    def _rewind(self, log_ns: int) -> None:
        self._at = self.timeline.index_at(log_ns)
        self.clock.set(log_ns)
        self._last_time_wall = -math.inf  # broadcast the clock at the next message

    def position(self) -> int:
        if self.status == self._Status.Ended:
            return self.end_ns
        return min(max(self.clock.now(), self.start_ns), self.end_ns)

    def state(self, did_seek: bool = False, request_id: str | None = None,
              at: int | None = None):
        """The playback state to send; ``at``: the position to report, if not the clock's."""
        from foxglove.websocket import PlaybackState

        return PlaybackState(status=self.status,
                             current_time=self.position() if at is None else at,
                             playback_speed=self.clock.speed, did_seek=did_seek,
                             request_id=request_id)

    def play(self) -> bool:
        """Play; after the end, from the start. Returns whether that was a seek."""
        self.waiting = False
        seek = self.status == self._Status.Ended
        if seek:
            self._rewind(self.start_ns)
        self.status = self._Status.Playing
        self.clock.run(True)
        return seek

    def pause(self) -> None:
        self.waiting = False
        if self.status == self._Status.Playing:
            self.clock.run(False)
            self.status = self._Status.Paused

    def seek(self, log_ns: int) -> None:
        self._rewind(min(max(int(log_ns), self.start_ns), self.end_ns))
        if self.status == self._Status.Ended:
            self.status = self._Status.Paused
            self.clock.run(False)

    def control(self, request):
        """Apply a viewer's PlaybackControlRequest; returns the state to answer with."""
        from foxglove.websocket import PlaybackCommand

        self.clock.set_speed(_clamp_speed(request.playback_speed))
        did_seek = request.seek_time is not None
        if did_seek:
            self.seek(request.seek_time)
        at = self.position()
        if request.playback_command == PlaybackCommand.Play:
            if self.play():  # after the end: from the start
                did_seek, at = True, self.start_ns
        elif request.playback_command == PlaybackCommand.Pause:
            self.pause()
            at = self.position()
        self.waiting = False
        self.controlled = True
        return self.state(did_seek, request.request_id, at)

    # --- streaming ---
    def step(self) -> float:
        """Log the messages that are due; returns how long to wait (s) before the next step."""
        if self.status != self._Status.Playing:
            return MAX_SLEEP_S
        tl = self.timeline
        now = self.clock.now()
        lo = self._at
        hi = min(len(tl) if self.unpaced else tl.due(now), lo + MAX_BATCH)
        if hi > lo:
            times = tl.time_list
            wall = time.monotonic()
            if wall - self._last_time_wall >= TIME_BROADCAST_S:
                self.server.broadcast_time(times[hi - 1])
                self._last_time_wall = wall
            channels, payloads = tl.channels, tl.payloads
            for k in range(lo, hi):
                channels[k].log(payloads[k], log_time=times[k])
            self._at = hi
            return 0.0
        if lo < len(tl):
            return min((tl.time_list[lo] - now) / self.clock.speed / names.NS_PER_S, MAX_SLEEP_S)
        # the end of every log
        self.server.broadcast_time(self.end_ns)
        if self.loop:
            self._rewind(self.start_ns)
            # a new session: viewers reset their clock and drop what they hold (Lichtblick
            # keeps its plots across a clock that goes back; the Foxglove app also gets the
            # seek in the playback state)
            self.server.clear_session()
            self.announce(did_seek=True)
            return 0.0
        self.status = self._Status.Ended
        self.clock.run(False)
        self.announce()
        return MAX_SLEEP_S

    def announce(self, did_seek: bool = False) -> None:
        """Tell the viewers that read playback states that the state changed on its own."""
        if self.controlled:
            self.server.broadcast_playback_state(self.state(did_seek))



class _Subscriptions:
    """When viewers subscribed; playback starts once a burst of subscriptions has settled."""

    def __init__(self) -> None:
        self._last: float | None = None  # monotonic seconds of the latest one

    def mark(self) -> None:
        self._last = time.monotonic()  # a float store: no lock needed

    def settled(self) -> bool:
        last = self._last
        return last is not None and time.monotonic() - last >= SUBSCRIBE_SETTLE_S


def _listener(player: _Player, subscribed: _Subscriptions):
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        # called on the server's threads
        def on_subscribe(self, client, channel) -> None:
            subscribed.mark()  # no lock here: the replay loop may hold it while logging

        def on_playback_control_request(self, playback_control_request):
            with player.lock:
                return player.control(playback_control_request)

    return Listener()


def _start_server(host: str, port: int, name: str, listener, context, time_range,
                  backlog: int = MESSAGE_BACKLOG):
    import foxglove
    from foxglove.websocket import Capability

    try:
        return foxglove.start_server(
            name=name, host=host, port=port, context=context, server_listener=listener,
            capabilities=[Capability.Time, Capability.PlaybackControl],
            playback_time_range=time_range, message_backlog_size=backlog)
    except RuntimeError as e:
        detail = re.sub(r"^(FoxgloveError: )?(Failed to bind port: )?|\s*\(os error \d+\)", "",
                        " ".join(str(e).split()))
        detail = detail[:1].lower() + detail[1:]
        hint = " (is another replay running? choose another --port)" if "in use" in detail else ""
        raise RiotlogError(f"cannot listen on {host}:{port}: {detail}{hint}") from e


def _url(host: str, port: int) -> str:
    if host in ("", "0.0.0.0"):
        host = "127.0.0.1"
    elif host == "::":
        host = "::1"
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def serve(logs: list[Path], *, speed: float = 1.0, loop: bool = False,
          host: str = names.REPLAY_HOST, port: int = names.REPLAY_PORT,
          on_ready: Callable[[Ready], None] | None = None,
          stop_event: threading.Event | None = None, unpaced: bool = False) -> bool:
    """Replay ``logs`` on a WebSocket server at ``host:port`` until stopped.

    ``speed`` is a factor of real time; ``port`` 0 picks a free port. ``on_ready`` gets a
    :class:`Ready` (its ``str`` is the ws:// URL) once the server listens. Returns when
    ``stop_event`` is set (False) or on KeyboardInterrupt (True: interrupted, so that the CLI
    exits 130), the server stopped. A missing or corrupt
    log, a bad speed or a port in use is a :class:`RiotlogError`, raised before anything
    listens. ``unpaced`` (benchmarks): once playing, every message is sent as fast as the
    server takes them, whatever the speed.
    """
    import foxglove

    paths = [Path(p) for p in logs]
    if not paths:
        raise RiotlogError("no log to replay")
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise RiotlogError(f"speed must be a positive number of times real time, not {speed!r}")
    stop = stop_event if stop_event is not None else threading.Event()
    with ExitStack() as stack:
        opened = [_open_log(p) for p in paths]
        _unique_names(opened)
        _align_starts(opened)
        context = foxglove.Context()
        topics = _advertise(opened, context)
        stack.callback(_close_channels, opened)
        start = min(log.start_ns for log in opened)
        end = max(log.end_ns for log in opened)
        player = _Player(opened, float(speed), loop, unpaced)
        subscribed = _Subscriptions()
        server = _start_server(
            host, port, "riotlog replay: " + ", ".join(lg.name for lg in opened),
            _listener(player, subscribed), context, (start, end),
            max(MESSAGE_BACKLOG, len(player.timeline)))
        player.server = server
        try:
            if on_ready is not None:
                on_ready(Ready(_url(host, server.port), server.app_url(), tuple(paths),
                               tuple(topics), start, end, float(speed), loop))
            while not stop.is_set():
                with player.lock:
                    if player.waiting and subscribed.settled():
                        player.play()
                        player.announce()
                    delay = player.step()
                if delay > 0:
                    stop.wait(delay)
        except KeyboardInterrupt:
            return True
        finally:
            server.stop()
    return False


def _close_channels(logs: list[_Log]) -> None:
    for log in logs:
        for channel, _ in log.channels.values():
            channel.close()
