"""``riotlog attention RUN --log LOG``: a run's self-attention maps on a log's windows, as PNG
figures and, with ``into_log``, as the image channel ``/est/RUN/attention`` of the log.

The maps come from :mod:`riotlog.train.attention` (honest inference over the whole sequence,
the chosen windows' weights recorded on the way), the pictures from
:mod:`riotlog.view.attention`, the channel is written by :func:`riotlog.lake.logs.write_images`.
Without ``at``, the figures show the window in the middle of the sequence and the channel
holds every window; with ``at``, both hold the windows at those times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from riotlog import atomic
from riotlog.errors import RiotlogError
from riotlog.lake import lock
from riotlog.schemas import names


@dataclass
class AttentionReport:
    version: str
    log: Path
    networks: list[str]
    windows: int  #: windows whose maps were taken
    pngs: list[Path] = field(default_factory=list)
    topic: str | None = None  #: the channel written into the log, if any


def default_lake(log: Path) -> Path:
    """A lake's log is ``LAKE/logs/<seq_id>.mcap``."""
    return Path(log).resolve().parent.parent


def png_name(seq_id: str, t_s: float, network: str) -> str:
    """The PNG of a window at ``t_s`` seconds from the sequence's first sample."""
    return f"attention-{seq_id}-t{t_s:08.2f}s-{network}.png"


def run(version: str, log: Path, *, lake: Path | None = None, at: list[float] | None = None,
        out: Path | None = None, into_log: bool = False, device: str = "cpu",
        progress=None) -> AttentionReport:
    from riotlog.train import attention
    from riotlog.view import attention as pictures

    log = Path(log)
    if not log.is_file():
        raise RiotlogError(f"{log}: no such log")
    lake = Path(lake) if lake is not None else default_lake(log)
    # figures: the windows at ``at``, else the middle one; the channel: those at ``at``, else all
    found, info = attention.attention(lake, version, log, at or None,
                                      middle_only=not at and not into_log, device=device)
    if not found:
        raise RiotlogError(f"{log}: no window to show")
    networks = list(found[0].maps)
    report = AttentionReport(version, log, networks, len(found))
    figures = found if at else [found[len(found) // 2]]
    out = Path(out) if out is not None else (
        lake / names.LAKE_REPORTS / f"attention-{version}")
    model = info.model
    for i, w in enumerate(figures):
        for net in networks:
            title = (f"{version} ({model}, {net} network): self-attention on {w.seq_id}, "
                     f"window at {w.t_s:.2f} s (samples {w.start}-"
                     f"{w.start + w.maps[net].shape[-1] - 1}), honest inference")
            path = out / png_name(w.seq_id, w.t_s, net)
            atomic.write_bytes(path, pictures.figure_png(w.maps[net], title))
            report.pngs.append(path)
        if progress:
            progress(i + 1, len(figures))
    if into_log:
        frames = [pictures.frame_png([w.maps[n] for n in networks]) for w in found]
        topic = names.topic_est_attention(version)
        with lock.lake_locked(lake, f"riotlog attention {version} --into-log"):
            _write_frames(log, topic, found, frames, version, model, networks, at)
        report.topic = topic
    return report


def _write_frames(log, topic, found, frames, version, model, networks, at) -> None:
    """The image channel, read again under the lake's lock: another writer's version kept."""
    from riotlog.lake import logs

    logs.write_images(logs.read_all(log), topic, [w.t_ns for w in found], frames,
                      names.frame_est(version),
                      meta=(names.METADATA_ATTENTION, {
                          "version": version, "model": model, "networks": ",".join(networks),
                          "layout": "columns: heads of each network in this order; rows: "
                                    "encoder layers; each map query (down) by key (across), "
                                    "its colour scale ending at the 99.5th percentile "
                                    "of its nonzero weights",
                          "at": "every window" if at is None else ",".join(f"{a:g}" for a in at)}))
