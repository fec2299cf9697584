"""A sequence's MCAP log: written from a Recording, read back for info and later stages.

Channels (names in riotlog.schemas.names): ``/imu`` (riotlog.Imu), ``/gt/pose``
(foxglove.PoseInFrame), ``/gt/trail`` (foxglove.PosesInFrame, the recent path), ``/tf``
(foxglove.FrameTransform world -> phone_gt); a metadata record describing the sequence;
the two source CSV files as attachments.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import riotlog
from riotlog.errors import RiotlogError
from riotlog.mcap_writer import LogWriter
from riotlog.recording import Recording
from riotlog.schemas import channels as ch
from riotlog.schemas import names

LIBRARY = f"riotlog {riotlog.__version__}"


def log_path(lake: Path, seq_id: str) -> Path:
    return Path(lake) / names.LAKE_LOGS / f"{seq_id}{names.LOG_SUFFIX}"


def add_pose_channels(w: LogWriter, t_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray, *,
                      pose_topic: str, trail_topic: str, tf_topic: str, frame: str,
                      extra: list[tuple[int, object]] | None = None) -> None:
    """Pose, trail and transform channels of one trajectory (ground truth or an estimate).

    ``extra`` channels, one message a sample, go into the same rows as the poses.
    """
    pose_id = w.add_channel(pose_topic, ch.foxglove_schema(names.SCHEMA_POSE))
    tf_id = w.add_channel(tf_topic, ch.foxglove_schema(names.SCHEMA_TF))
    trail_id = w.add_channel(trail_topic, ch.foxglove_schema(names.SCHEMA_POSES))
    tf_at = np.arange(len(t_ns)) % (names.SYN_RATE_HZ // names.TF_RATE_HZ) == 0
    w.add_rows(t_ns, [(pose_id, ch.encode_pose_in_frame(t_ns, pos, quat)), *(extra or []),
                      (tf_id, ch.encode_frame_transform(t_ns, frame, pos, quat), tf_at)])
    at, idx, present = ch.trail_indices(len(t_ns))
    w.add_messages(trail_id, t_ns[at], ch.encode_trail(t_ns[at], pos, quat, idx, present))


def write_log(path: Path, rec: Recording, sources: list[tuple[str, bytes]],
              extra_metadata: dict[str, str] | None = None) -> int:
    """Write ``rec`` as an MCAP log at ``path`` (atomically); returns its size in bytes."""
    w = LogWriter(path, library=LIBRARY, overwrite=True)
    imu_id = w.add_channel(names.TOPIC_IMU, ch.imu_schema())
    imu = ch.encode_imu(rec.t_ns, rec.gyro, rec.accel, rec.gravity, rec.user_accel, rec.mag,
                        rec.attitude, np.arange(rec.n), rec.flags)
    add_pose_channels(w, rec.t_ns, rec.pos, rec.quat, pose_topic=names.TOPIC_GT_POSE,
                      trail_topic=names.TOPIC_GT_TRAIL, tf_topic=names.TOPIC_TF,
                      frame=names.FRAME_GT,
                      extra=[(imu_id, imu)])
    meta = dict(rec.metadata)
    meta.update({
        "n_samples": str(rec.n), "rate_hz": str(names.SYN_RATE_HZ),
        "duration_s": f"{rec.duration_s():.2f}", "distance_m": f"{rec.distance_m():.3f}",
        "quality": json.dumps(rec.quality.__dict__), "written_by": LIBRARY,
    })
    meta.update(extra_metadata or {})
    w.add_metadata(names.METADATA_SEQUENCE, meta)
    for name, data in sources:
        w.add_attachment(name, names.MEDIA_TYPE_CSV, data)
    w.close()
    return path.stat().st_size


@dataclass
class ChannelInfo:
    id: int
    topic: str
    schema: str
    encoding: str
    messages: int


@dataclass
class LogInfo:
    path: str
    size_bytes: int
    library: str
    profile: str
    start_ns: int
    end_ns: int
    messages: int
    chunks: int
    channels: list[ChannelInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[dict]

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["channels"] = [c.__dict__ for c in self.channels]
        d["duration_s"] = (self.end_ns - self.start_ns) / 1e9
        return d


def info(path: Path) -> LogInfo:
    """Channels, schemas, counts, time range, metadata and attachments of a log."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    try:
        with open(path, "rb") as f:
            r = make_reader(f, validate_crcs=True)
            header = r.get_header()
            s = r.get_summary()
            if s is None:
                raise RiotlogError(f"{path}: no summary section (not a complete MCAP file)")
            counts = s.statistics.channel_message_counts if s.statistics else {}
            chans = [ChannelInfo(c.id, c.topic, s.schemas[c.schema_id].name if c.schema_id else "",
                                 c.message_encoding, counts.get(c.id, 0))
                     for c in sorted(s.channels.values(), key=lambda c: c.topic)]
            meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
            atts = [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
                    for a in r.iter_attachments()]
            st = s.statistics
            return LogInfo(str(path), path.stat().st_size, header.library, header.profile,
                           st.message_start_time if st else 0, st.message_end_time if st else 0,
                           st.message_count if st else 0, len(s.chunk_indexes), chans, meta, atts)
    except FileNotFoundError:
        raise RiotlogError(f"{path}: no such file") from None
    except (McapError, ValueError, KeyError, EOFError) as e:
        raise RiotlogError(f"{path}: not a valid MCAP file ({type(e).__name__}: {e})") from e
