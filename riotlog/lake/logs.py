"""A sequence's MCAP log: written from a Recording, read back for info and later stages.

Channels (names in riotlog.schemas.names): ``/imu`` (riotlog.Imu), ``/gt/pose``
(foxglove.PoseInFrame), ``/gt/travel`` (foxglove.PoseInFrame, turned to the direction of
travel), ``/gt/trail`` (foxglove.PosesInFrame, the recent path), ``/gt/path`` (the path so
far), ``/tf`` (foxglove.FrameTransform world -> phone_gt), ``/gt/status``
(foxglove.SceneUpdate, where the ground truth does not cover the log); a metadata record
describing the sequence (its ``gt_spans_s``: where the ground truth is); the two source CSV
files as attachments.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import riotlog
from riotlog.errors import RiotlogError
from riotlog.mcap import bulkread
# commands read logs through the bulk reader: columns, no Python loop over messages
from riotlog.mcap.bulkread import BulkLog, open_bulk  # noqa: F401
# a log is read through the one reader, riotlog.mcap.reader; re-exported for the lake's users
from riotlog.mcap.reader import ChannelMessages, LogContents, info, read_all  # noqa: F401
from riotlog.mcap.writer import LogWriter
from riotlog.lake.recording import Recording
from riotlog.lake import channels as enc
from riotlog.schemas import channels as ch
from riotlog.schemas.channels import ChannelSchema
from riotlog.schemas import names

LIBRARY = f"riotlog {riotlog.__version__}"


def log_path(lake: Path, seq_id: str) -> Path:
    return Path(lake) / names.LAKE_LOGS / f"{seq_id}{names.LOG_SUFFIX}"


def add_pose_channels(w: LogWriter, t_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray, *,
                      pose_topic: str, trail_topic: str, tf_topic: str, frame: str,
                      travel_topic: str, path_topic: str,
                      extra: list[tuple[int, object]] | None = None) -> None:
    """Pose, travel, trail, path and transform channels of one trajectory (ground truth or an
    estimate): the pose and ``extra`` channels (one message a sample) in the same rows, the
    transform and the pose turned to its direction of travel at TF_RATE_HZ in those rows (an
    arrow needs no more: at 100 Hz the travel channel cost as much as the pose's, 11% of a
    log), the trail (the last seconds) and the path (all of it so far) at their rates.

    The transform of a row comes first (the first sample always has one): at every time a
    viewer meets a frame's transform before any message placed in ``world``.
    """
    pose_id = w.add_channel(pose_topic, ch.foxglove_schema(names.SCHEMA_POSE))
    travel_id = w.add_channel(travel_topic, ch.foxglove_schema(names.SCHEMA_POSE))
    tf_id = w.add_channel(tf_topic, ch.foxglove_schema(names.SCHEMA_TF))
    trail_id = w.add_channel(trail_topic, ch.foxglove_schema(names.SCHEMA_POSES))
    path_id = w.add_channel(path_topic, ch.foxglove_schema(names.SCHEMA_POSES))
    tf_at = np.arange(len(t_ns)) % (names.SYN_RATE_HZ // names.TF_RATE_HZ) == 0
    w.add_rows(t_ns, [(tf_id, enc.encode_frame_transform(t_ns, frame, pos, quat), tf_at),
                      (pose_id, enc.encode_pose_in_frame(t_ns, pos, quat)),
                      (travel_id, enc.encode_travel(t_ns, pos, quat), tf_at), *(extra or [])])
    at, idx, present = enc.trail_indices(len(t_ns))
    w.add_messages(trail_id, t_ns[at], enc.encode_trail(t_ns[at], pos, quat, idx, present))
    if len(t_ns):
        at, path = enc.encode_path(t_ns, pos)
        w.add_messages(path_id, t_ns[at], path)


def add_gt_status(w: LogWriter, t_ns: np.ndarray, pos: np.ndarray,
                  spans: list[tuple[int, int]]) -> None:
    """``/gt/status`` where the ground truth ``spans`` (sample index spans of ``t_ns``,
    :func:`riotlog.lake.channels.gt_spans`) leave part of the log uncovered; nothing where
    they cover it. ``pos`` (n, 3): the ground truth at every sample (NaN where none)."""
    got = enc.encode_gt_status(t_ns, pos, spans)  # nothing where they cover the log
    if not got:
        return
    cid = w.add_channel(names.TOPIC_GT_STATUS, ch.foxglove_schema(names.SCHEMA_SCENE_UPDATE))
    t = np.array([a for a, _ in got], dtype=np.int64)
    w.add_raw_messages(cid, t, t, np.arange(len(got)), [b for _, b in got])


def write_log(path: Path, rec: Recording, sources: list[tuple[str, bytes]],
              extra_metadata: dict[str, str] | None = None) -> int:
    """Write ``rec`` as an MCAP log at ``path`` (atomically); returns its size in bytes."""
    w = LogWriter(path, library=LIBRARY, overwrite=True)
    imu_id = w.add_channel(names.TOPIC_IMU, ch.imu_schema())
    imu = enc.encode_imu(rec.t_ns, rec.gyro, rec.accel, rec.gravity, rec.user_accel, rec.mag,
                        rec.attitude, rec.samples_index, rec.flags)
    gt = rec.has_gt
    poses = dict(pose_topic=names.TOPIC_GT_POSE, trail_topic=names.TOPIC_GT_TRAIL,
                 tf_topic=names.TOPIC_TF, frame=names.FRAME_GT,
                 travel_topic=names.TOPIC_GT_TRAVEL, path_topic=names.TOPIC_GT_PATH)
    if gt.all():
        add_pose_channels(w, rec.t_ns, rec.pos, rec.quat, extra=[(imu_id, imu)], **poses)
    else:  # ground truth where there is some (never NaN poses), the IMU at every sample
        w.add_rows(rec.t_ns, [(imu_id, imu)])
        add_pose_channels(w, rec.t_ns[gt], rec.pos[gt], rec.quat[gt], **poses)
    spans = enc.gt_spans(rec.t_ns, gt)
    add_gt_status(w, rec.t_ns, rec.pos, spans)
    meta = dict(rec.metadata)
    meta.update({
        "n_samples": str(rec.n), "rate_hz": str(names.SYN_RATE_HZ),
        "duration_s": f"{rec.duration_s():.2f}", "distance_m": f"{rec.distance_m():.3f}",
        "quality": json.dumps(rec.quality.__dict__), "written_by": LIBRARY,
        names.GT_SPANS_KEY: json.dumps(enc.gt_spans_seconds(rec.t_ns, spans)),
        **rec.clock_metadata(),
    })
    if rec.imu_fields != names.IMU_FIELDS_ALL or rec.gt_source != names.GT_VICON:
        # what this device and ground truth lack; logs of iPhone + Vicon sequences say nothing new
        meta.update({"imu_fields": ",".join(rec.imu_fields), "gt_source": rec.gt_source,
                     "gt_samples": str(int(gt.sum()))})
        meta.update({k: str(v) for k, v in rec.figures.items()})
    meta.update(extra_metadata or {})
    w.add_metadata(names.METADATA_SEQUENCE, meta)
    for name, data in sources:
        w.add_attachment(name, names.MEDIA_TYPE_CSV, data)
    w.close()
    return path.stat().st_size


# --- rewriting a log -------------------------------------------------------------------------
def rewrite(contents: LogContents, *, keep_channel=lambda topic: True,
            keep_metadata_record=lambda record: True, add=None) -> int:
    """Write ``contents`` back to its path atomically.

    The channels and metadata records that ``keep_channel(topic)`` and
    ``keep_metadata_record(record)`` accept are copied unchanged (ids, sequence numbers,
    times, bytes); ``add(writer)`` adds the rest. Returns the new size in bytes.
    """
    w = LogWriter(contents.path, library=LIBRARY, profile=contents.profile, overwrite=True)
    kept = [c for c in contents.channels.values() if keep_channel(c.channel.topic)]
    for c in sorted(kept, key=lambda c: c.channel.id):
        s = c.schema
        schema = ChannelSchema(s.name, s.encoding, s.data) if s is not None else None
        w.add_channel(c.channel.topic, schema, c.channel.message_encoding,
                      dict(c.channel.metadata), channel_id=c.channel.id,
                      schema_id=s.id if s is not None else None)
    # transforms first: at equal log times the merge keeps this order, so a viewer meets a
    # frame's transform before the messages placed in it
    for c in sorted(kept, key=lambda c: c.schema is None or c.schema.name != names.SCHEMA_TF):
        if c.data:
            order = np.argsort(np.asarray(c.log_time, dtype=np.int64), kind="stable")
            w.add_raw_messages(c.channel.id, np.asarray(c.log_time, dtype=np.int64)[order],
                               np.asarray(c.publish_time, dtype=np.int64)[order],
                               np.asarray(c.sequence, dtype=np.int64)[order],
                               [c.data[i] for i in order])
    for m in contents.metadata:
        if keep_metadata_record(m):
            w.add_metadata(m.name, dict(m.metadata))
    for a in contents.attachments:
        w.add_attachment(a.name, a.media_type, a.data, log_time=a.log_time,
                         create_time=a.create_time)
    if add is not None:
        add(w)
    w.close()
    return contents.path.stat().st_size


def rewrite_log(path: Path, *, keep_channel=lambda topic: True,
                keep_metadata_record=lambda record: True, add=None) -> int:
    """Rewrite the log at ``path`` atomically, copying what it keeps.

    Chunks that hold only kept channels (``keep_channel(topic)``) are copied byte for byte,
    compressed, with their message indexes, once their CRCs are checked (a damaged log is
    refused in one line, never copied on); the kept messages of chunks that also hold
    dropped channels are written again (ids, sequence numbers, times and bytes unchanged).
    Metadata records that ``keep_metadata_record(record)`` accepts and every attachment are
    kept; ``add(writer)`` adds new channels, whose messages go into chunks of their own.
    Returns the new size in bytes.
    """
    path = Path(path)
    log = bulkread.open_bulk(path)
    kept = {cid for cid, c in log.channels.items() if keep_channel(c.topic)}
    chunks = log.chunks()
    attachments = log.attachments()
    w = LogWriter(path, library=LIBRARY, profile=log.profile, overwrite=True)
    for cid in sorted(kept):
        c, s = log.channels[cid], log.schema(cid)
        schema = ChannelSchema(s.name, s.encoding, s.data) if s is not None else None
        w.add_channel(c.topic, schema, c.message_encoding, dict(c.metadata), channel_id=cid,
                      schema_id=s.id if s is not None else None)
    log.check_chunks([c for c in chunks if c.channels <= kept])  # copied, so checked first
    mixed = []
    for chunk in chunks:
        if chunk.channels <= kept:
            w.copy_chunk(chunk)
        elif chunk.channels & kept:
            mixed.append(chunk.index)
    if mixed:
        msgs = log.messages(sorted(kept), chunk_indexes=mixed)
        for cid in np.unique(msgs.channel).tolist():
            m = msgs.of(cid).in_time_order()
            blob, offsets = m.packed()
            w.add_packed_messages(cid, m.log_time, m.publish_time, m.sequence, blob, offsets)
    for m in log.metadata:
        if keep_metadata_record(m):
            w.add_metadata(m.name, dict(m.metadata))
    for a in attachments:
        w.add_attachment(a.name, a.media_type, a.data, log_time=a.log_time,
                         create_time=a.create_time)
    if add is not None:
        add(w)
    w.close()
    return path.stat().st_size


def check_log(path: Path) -> None:
    """Read every chunk of the log at ``path`` and check its CRC (one-line RiotlogError)."""
    log = bulkread.open_bulk(Path(path))
    log.check_chunks(log.chunks())


def read_poses(log: BulkLog, topic: str, got=None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(t_ns (n,), pos (n, 3), quat (n, 4) w,x,y,z) of a foxglove.PoseInFrame channel, in
    file order; None: the log has no such channel. ``got``: its (messages, schema) if read
    already (:meth:`BulkLog.topics_messages`)."""
    got = log.topic(topic) if got is None else got
    if got is None:
        return None
    msgs, schema = got
    pos, quat = enc.decode_pose_in_frame(msgs, schema, log.path)
    return msgs.log_time, pos, quat


def read_covariance(log: BulkLog, topic: str, got=None) -> tuple[np.ndarray, np.ndarray] | None:
    """(t_ns (n,), cov (n, 3, 3) m²) of a riotlog.PositionCovariance channel, in file order;
    None: the log has no such channel. ``got``: its (messages, schema) if read already."""
    got = log.topic(topic) if got is None else got
    if got is None:
        return None
    msgs, schema = got
    return msgs.log_time, enc.decode_covariance(msgs, schema, log.path)


def read_estimate(log: BulkLog, version: str, channels: dict | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | None:
    """(t_ns (n,), pos (n, 3), quat (n, 4), cov (n, 3, 3) or None) of version ``version``, in
    file order: its ``/est/V/pose`` and, where the log has it, its ``/est/V/covariance``
    (one a pose, at the same times: a RiotlogError naming the log where not). None: the log
    has no such version. ``channels``: :meth:`BulkLog.topics_messages` of both topics if
    read already (a topic it lacks is not in the log)."""
    pose_t, cov_t = names.topic_est_pose(version), names.topic_est_covariance(version)
    if channels is None:
        channels = log.topics_messages([pose_t, cov_t])
    if pose_t not in channels:
        return None
    t, pos, quat = read_poses(log, pose_t, channels[pose_t])
    got = read_covariance(log, cov_t, channels[cov_t]) if cov_t in channels else None
    if got is None:
        return t, pos, quat, None
    if not np.array_equal(got[0], t):
        raise RiotlogError(f"{log.path}: {cov_t} has {got[0].shape[0]} messages that are not "
                           f"at the times of the {t.shape[0]} of {pose_t}: expected one a pose")
    return t, pos, quat, got[1]


def decode_poses(msgs: ChannelMessages) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_ns (n,), pos (n, 3), quat (n, 4) w,x,y,z) of a foxglove.PoseInFrame channel."""
    decode = ch.decoder(msgs.schema.name, msgs.schema.data)
    n = len(msgs.data)
    pos = np.empty((n, 3))
    quat = np.empty((n, 4))
    for i, raw in enumerate(msgs.data):
        p = decode(raw).pose
        pos[i] = (p.position.x, p.position.y, p.position.z)
        quat[i] = (p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z)
    return np.asarray(msgs.log_time, dtype=np.int64), pos, quat


def write_estimates(log: Path | LogContents, version: str, t_ns: np.ndarray, pos: np.ndarray,
                    quat: np.ndarray, meta: dict[str, str], gt: np.ndarray | None = None,
                    cov: np.ndarray | None = None) -> int:
    """Replace version ``version``'s channels in the log with these estimates.

    Writes ``/est/V/pose``, ``/est/V/travel``, ``/est/V/trail``, ``/est/V/path``,
    ``/est/V/tf`` (world -> phone_est/V) (:func:`add_pose_channels`), where the ground truth
    ``gt`` (n, 3) is given ``/est/V/error``, and where the covariance ``cov`` (n, 3, 3) m² is
    given ``/est/V/covariance`` (one a pose, in the same rows) and ``/est/V/ellipse`` (its
    2-sigma ellipse at ELLIPSE_RATE_HZ); a
    ``riotlog.estimate`` metadata record says what made them. The version's earlier
    channels all go (a covariance the new estimate lacks too). Every other record is kept
    unchanged, the chunks of other channels copied as they are (:func:`rewrite_log`).
    """
    path = log.path if isinstance(log, LogContents) else Path(log)
    prefix = names.est_prefix(version)

    def add(w: LogWriter) -> None:
        extra = []
        if gt is not None:
            eid = w.add_channel(names.topic_est_error(version), ch.error_schema())
            extra.append((eid, enc.encode_error(t_ns, pos, gt)))
        if cov is not None:
            cid = w.add_channel(names.topic_est_covariance(version), ch.covariance_schema())
            extra.append((cid, enc.encode_covariance(t_ns, cov)))
        add_pose_channels(w, t_ns, pos, quat, pose_topic=names.topic_est_pose(version),
                          trail_topic=names.topic_est_trail(version),
                          tf_topic=names.topic_est_tf(version), frame=names.frame_est(version),
                          travel_topic=names.topic_est_travel(version),
                          path_topic=names.topic_est_path(version), extra=extra)
        if cov is not None and len(t_ns):
            at = enc.ellipse_indices(len(t_ns))
            lid = w.add_channel(names.topic_est_ellipse(version),
                                ch.foxglove_schema(names.SCHEMA_SCENE_UPDATE))
            w.add_messages(lid, t_ns[at], enc.encode_ellipse(t_ns[at], pos[at], cov[at]))
        w.add_metadata(names.METADATA_ESTIMATE, {"version": version, **meta})

    def keep_meta(m) -> bool:
        return not (m.name == names.METADATA_ESTIMATE and m.metadata.get("version") == version)

    return rewrite_log(path, keep_channel=lambda topic: not topic.startswith(prefix),
                       keep_metadata_record=keep_meta, add=add)


def write_images(contents: LogContents, topic: str, t_ns: np.ndarray, pngs: list[bytes],
                 frame_id: str, meta: tuple[str, dict[str, str]] | None = None) -> int:
    """Replace the channel ``topic`` with ``foxglove.CompressedImage`` PNG messages at
    ``t_ns`` (and a metadata record ``meta`` = (name, record), replacing one of that name
    whose ``topic`` key is ``topic``). Every other record is kept unchanged."""
    schema = ch.foxglove_schema(names.SCHEMA_COMPRESSED_IMAGE)
    cls = ch.message_type(schema)
    t_ns = np.asarray(t_ns, dtype=np.int64)
    payloads = []
    for t, png in zip(t_ns.tolist(), pngs):
        m = cls(frame_id=frame_id, data=png, format=names.IMAGE_FORMAT_PNG)
        m.timestamp.seconds, m.timestamp.nanos = divmod(int(t), names.NS_PER_S)
        payloads.append(m.SerializeToString())

    def add(w: LogWriter) -> None:
        cid = w.add_channel(topic, schema)
        w.add_raw_messages(cid, t_ns, t_ns, np.arange(len(payloads)), payloads)
        if meta is not None:
            w.add_metadata(meta[0], {"topic": topic, **meta[1]})

    def keep_meta(m) -> bool:
        return meta is None or not (m.name == meta[0] and m.metadata.get("topic") == topic)

    return rewrite(contents, keep_channel=lambda t: t != topic, keep_metadata_record=keep_meta,
                   add=add)


def versions(topics) -> list[str]:
    """The estimate versions among a log's channel ``topics`` (those with an
    ``/est/V/pose`` channel)."""
    suffix = names.topic_est_pose("")[len(names.EST_PREFIX):]  # "/pose"
    out = set()
    for t in topics:
        if t.startswith(names.EST_PREFIX) and t.endswith(suffix):
            v = t[len(names.EST_PREFIX):-len(suffix)]
            if v and names.topic_est_pose(v) == t:
                out.add(v)
    return sorted(out)


def log_versions(log: Path) -> list[str]:
    """The estimate versions in a log, from its summary alone (no messages read)."""
    return versions(bulkread.open_bulk(log).topics)
