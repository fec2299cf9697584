"""Training throughput through the data loader, against a floor measured in the same run.

:func:`bench_train` takes a lake and a split (``riotlog bench train`` makes a synthetic one in
a temporary folder: ``synthesize`` -> ``ingest`` -> the ``by-sequence`` split), reads its train windows with
:func:`riotlog.train.data.read_windows`, and times training steps of the PAPER configuration
of a model (``<kind>-paper.json``, at ``batch_size``) two ways, interleaved step by step so
that drift in the machine's speed hits both alike:

* loader: batch from :class:`~riotlog.train.data.WindowLoader` (a shuffled index_select of
  the train windows), :func:`~riotlog.train.data.model_inputs` (standardise, re-reference,
  shift the priors), then :func:`~riotlog.train.steps.train_step` — what training does;
* floor: :func:`~riotlog.train.steps.train_step` on model inputs made beforehand, already
  on the device.

Same model, optimizer, batch size and number of steps; ``warmup`` steps (alternating the
two) are not timed; timed steps come in pairs, one of each, the order alternating from
pair to pair. The rates are of the median step of each side (the spreads of the steps and
of each pair's ratio are reported, :mod:`riotlog.timing`); ``ratio = floor_samples_per_s /
samples_per_s``: how much slower a step is through the loader; "the loader costs at most
10%" is ``ratio <= 1.10``. Reading the
windows from Parquet into memory happens once a run, not once a step: it is reported as
``load_seconds``, outside the ratio. Steps are cycle-1 steps (true priors) unless ``cycle=2``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

from riotlog.timing import DEFAULT_REPEATS, interleaved, summarise

TARGET_LOADER_RATIO = 1.10
BENCH_SPLIT = "bench"


def _forever(loader, start_epoch: int = 0) -> Iterator:  # type: ignore[no-untyped-def]
    epoch = start_epoch
    while True:
        yield from loader.batches(epoch)
        epoch += 1


def bench_train(lake: Path, split: str, model_kind: str = "riot", *, steps: int = 10, warmup: int = 5,
                batch_size: int | None = None, device: str = "auto", cycle: int = 1,
                seed: int = 0) -> dict[str, Any]:
    """Time ``steps`` training steps through the loader and ``steps`` on in-memory tensors,
    on the train windows of ``split`` of ``lake`` (ingested with the paper's window).

    ``batch_size``: default 64 on the CPU (a paper-size step takes about 1.5 s there), the
    paper config's 256 on CUDA. Returns model, device, batch_size, steps, warmup, cycle,
    samples_per_s, floor_samples_per_s, ratio, target_ratio, loader_ms_per_step (the extra
    time a step takes through the loader), loader_alone_ms_per_batch (batch + model inputs,
    no model), floor_ms_per_step, load_seconds, train_windows, torch_threads and
    config (the paper config, with the batch size used).
    """
    import dataclasses

    from riotlog.schemas import names
    from riotlog.train.config import MODEL_KINDS, builtin_config
    from riotlog.train.data import NormStats, WindowLoader, model_inputs, read_windows
    from riotlog.train.models import build_model
    from riotlog.train.distributed import resolve_device
    from riotlog.train.steps import (
        STAGE_POSITION,
        attitude_frozen,
        make_optimizer,
        set_train_mode,
        train_step,
        trainable,
    )

    from riotlog.lake import splits

    if model_kind not in MODEL_KINDS:
        raise ValueError(f"model_kind must be one of {MODEL_KINDS}, got {model_kind!r}")
    if steps < 1 or warmup < 0 or cycle not in (1, 2):
        raise ValueError(f"need steps >= 1, warmup >= 0 and cycle 1 or 2 (got {steps}, {warmup}, {cycle})")
    dev = resolve_device(device)
    cfg = builtin_config(f"{model_kind}-paper")
    b = batch_size or (cfg.train.batch_size if dev.type == "cuda" else 64)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, batch_size=b, device=str(dev)))
    frozen = attitude_frozen(cfg)

    def sync() -> None:
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    t0 = time.perf_counter()
    labels, _ = splits.load_split(lake, split)
    train = read_windows(lake, labels, names.SPLIT_TRAIN, quat=model_kind == "ariot")
    norm = NormStats.from_windows(train)
    loader = WindowLoader(train, b, shuffle=True, seed=seed, drop_last=True, device=dev)  # full batches
    sync()
    load_seconds = time.perf_counter() - t0
    if len(loader) == 0:
        raise ValueError(f"{len(train)} train windows make no batch of {b}: give more minutes or a smaller batch")

    torch.manual_seed(cfg.train.seed)
    model = build_model(cfg.model).to(dev)
    opt = make_optimizer(trainable(model, STAGE_POSITION, frozen), cfg)
    set_train_mode(model, frozen)
    clip = cfg.train.grad_clip
    through_loader = _forever(loader)
    floor_inputs = [model_inputs(batch, norm) for batch, _ in zip(_forever(loader, 1000), range(steps))]
    sync()

    def loader_step() -> None:
        train_step(model, model, opt, model_inputs(next(through_loader), norm), cycle, grad_clip=clip,
                   frozen_attitude=frozen)

    def floor_step(i: int) -> None:
        train_step(model, model, opt, floor_inputs[i], cycle, grad_clip=clip, frozen_attitude=frozen)

    for i in range(warmup):
        loader_step() if i % 2 == 0 else floor_step(i % steps)
    sync()
    loader_t: list[float] = []
    floor_t: list[float] = []
    for i in range(steps):  # pairs of steps, in alternating order: no side gains from going first
        for through in ((True, False) if i % 2 == 0 else (False, True)):
            t = time.perf_counter()
            loader_step() if through else floor_step(i)
            sync()
            (loader_t if through else floor_t).append(time.perf_counter() - t)
    s = summarise({"loader": loader_t, "floor": floor_t}, "loader", "floor")
    loader_med, floor_med = statistics.median(loader_t), statistics.median(floor_t)
    sps, floor_sps = b / loader_med, b / floor_med
    # the loader alone, no model: what the pairs above measure through the noise of the steps
    n_alone = 50
    sync()
    t = time.perf_counter()
    for _ in range(n_alone):
        model_inputs(next(through_loader), norm)
    sync()
    alone_ms = (time.perf_counter() - t) / n_alone * 1e3
    return {
        "model": model_kind,
        "device": str(dev) if dev.type != "cuda" else f"{dev} ({torch.cuda.get_device_name(dev)})",
        "batch_size": b,
        "steps": steps,
        "warmup": warmup,
        "cycle": cycle,
        "samples_per_s": round(sps, 4),
        "floor_samples_per_s": round(floor_sps, 4),
        "ratio": round(floor_sps / sps, 4),
        "target_ratio": TARGET_LOADER_RATIO,
        "loader_step_spread": s["loader_spread"],
        "floor_step_spread": s["floor_spread"],
        "pair_ratio_median": s["pair_ratio_median"],
        "pair_ratio_spread": s["pair_ratio_spread"],
        "loader_ms_per_step": round((loader_med - floor_med) * 1e3, 3),
        "loader_alone_ms_per_batch": round(alone_ms, 3),
        "floor_ms_per_step": round(floor_med * 1e3, 3),
        "load_seconds": round(load_seconds, 3),
        "train_windows": len(train),
        "torch_threads": torch.get_num_threads(),
        "config": cfg.to_dict(),
    }


def format_result(r: dict[str, Any]) -> list[str]:
    """The lines ``riotlog bench train`` prints for one result of :func:`bench_train`."""
    ok = "meets" if r["ratio"] <= r["target_ratio"] else "MISSES"
    return [
        (f"train {r['model']} (paper config), batch {r['batch_size']}, {r['steps']} timed steps after "
         f"{r['warmup']} warm-up, cycle {r['cycle']}, on {r['device']} ({r['torch_threads']} threads)"),
        (f"  loader  {r['samples_per_s']:10.1f} windows/s  (median step; spread of the steps "
         f"{r['loader_step_spread']:.2f})"),
        (f"  floor   {r['floor_samples_per_s']:10.1f} windows/s  (the same steps on tensors already in "
         f"memory; spread {r['floor_step_spread']:.2f})"),
        (f"  ratio floor/loader {r['ratio']:.3f}  (per pair: median {r['pair_ratio_median']:.3f}, "
         f"spread {r['pair_ratio_spread']:.2f}; {ok} the target <= {r['target_ratio']:.2f}); "
         f"the loader adds {r['loader_ms_per_step']:.2f} ms to a {r['floor_ms_per_step']:.1f} ms step "
         f"(alone, no model: {r['loader_alone_ms_per_batch']:.3f} ms a batch)"),
        f"  reading {r['train_windows']} train windows into memory took {r['load_seconds']:.2f} s (once a run)",
    ]


__all__ = ["TARGET_INFER_SHARE", "TARGET_LOADER_RATIO", "bench_infer", "bench_train", "format_infer",
           "format_result"]


# -- riotlog bench infer --------------------------------------------------------------------------

#: batched inference keeps at least this share of the model's own batching speed-up (the floor
#: measured in the same run). An absolute speed-up is the machine's, not the code's: with 8
#: sequences it can never pass 8, and on 2 cores a riot-small forward pass is compute-bound
#: already at a batch of one (2.0 ms of CPU against 9.9 ms for a batch of 8, one thread), so
#: on one thread the model itself gains 1.6x from a batch of 8 here (docs/performance.md).
TARGET_INFER_SHARE = 0.9


def _forward_passes(model, n_windows: list[int], window: int, n_features: int, passes: int,
                    batched: bool) -> None:
    """The model's forward passes of recursive inference and nothing else: ``passes`` a
    window, window w of every sequence that has one in one batch (``batched``) or each
    sequence's windows one at a time. Inputs are fixed random tensors: a forward pass takes
    the same time whatever the values."""
    g = torch.Generator().manual_seed(0)
    b = len(n_windows)
    x = torch.randn(b, window, n_features, generator=g)  # (b, T, F)
    p = torch.randn(b, window, 3, generator=g)  # (b, T, 3)
    with torch.no_grad():
        if batched:
            for w in range(max(n_windows)):
                active = sum(1 for n in n_windows if n > w)
                for _ in range(passes):
                    model(x[:active], p[:active])
        else:
            for n in n_windows:
                for _ in range(n * passes):
                    model(x[:1], p[:1])


#: the members of the ensemble ``bench infer`` times beside the single model
BENCH_ENSEMBLE_MEMBERS = 3


def bench_infer(seqs: list, model_kind: str = "riot", *, passes: int = 3,
                seed: int = 0, repeats: int = DEFAULT_REPEATS,
                members: int = BENCH_ENSEMBLE_MEMBERS) -> dict[str, Any]:
    """Recursive inference of ``seqs`` (:class:`~riotlog.odometry.estimator.SequenceInput`)
    through :class:`~riotlog.train.estimator.RunEstimator`, what ``riotlog infer RUN`` runs,
    in the input frame of the small configuration of ``model_kind`` (the level frame: each
    sequence's heading filter, inputs turned window by window): batched across sequences and,
    in the same run, one sequence at a time; ``speedup`` = alone / batched.

    The floor of the speed-up: the same model's forward passes alone, the same windows and
    passes in the same batches, against one at a time (``model_speedup``): what batching
    gains the network itself on this machine. Target: ``speedup >= TARGET_INFER_SHARE *
    model_speedup`` (``share`` = speedup / model_speedup), so that the estimator's own work
    (the heading filter, frames, priors) does not eat what batching gains. All four sides
    ``repeats`` times, interleaved (:mod:`riotlog.timing`); the rates are of the medians.

    The model has its initial weights: the time of a forward pass does not depend on what
    the weights are. Returns model, config, input_frame, sequences, windows, passes,
    windows_per_s (batched), floor_windows_per_s (one at a time), speedup, model_speedup,
    share, target_share, target_speedup (target_share * model_speedup),
    estimator_over_model (batched: the estimator's time over its model's passes), the spreads;
    ekf_windows_per_s, ekf_over_single (``RUN-ekf``'s rate over the single model's batched
    one: the recursion plus :mod:`riotlog.odometry.ekf` a sequence) and ekf_spread.

    In the same interleaved run, an :class:`~riotlog.train.ensemble.Ensemble` of ``members``
    such models (seeds ``seed`` ..), batched: ``ensemble_members``,
    ``ensemble_windows_per_s``, ``ensemble_over_single`` (its time over the single model's,
    batched; ``members`` at most if the members' passes are all it adds) and
    ``ensemble_spread``.
    """
    import numpy as np

    from riotlog.schemas import names
    from riotlog.schemas.runinfo import RunInfo
    from riotlog.train.config import builtin_config
    from riotlog.train.data import NormStats
    from riotlog.train.ekf_estimator import EkfEstimator
    from riotlog.train.ensemble import Ensemble
    from riotlog.train.estimator import RunEstimator, _starts
    from riotlog.train.models import build_model

    cfg = builtin_config(f"{model_kind}-small")
    torch.manual_seed(seed)
    model = build_model(cfg.model).eval()
    window, stride = cfg.model.window, cfg.model.window // 2
    frame = cfg.train.input_frame
    feats = (names.FEATURES_IMU6 if cfg.train.features == names.FEATURES_IMU6_WALK
             else cfg.train.features)
    x = np.concatenate([s.features(feats) for s in seqs])
    norm = NormStats(cfg.train.features, tuple(x.mean(0).tolist()), tuple(x.std(0).tolist()))
    info = RunInfo(version="bench", model=model_kind, split="bench", window=window,
                   stride=stride, features=cfg.train.features, input_frame=frame)
    est = RunEstimator.of_model(model, norm, info, passes=passes)
    ekf_est = EkfEstimator(est)  # RUN-ekf: the same recursion, then the filter
    others = []
    for k in range(1, members):
        torch.manual_seed(seed + k)
        others.append(build_model(cfg.model).eval())
    ens = RunEstimator.of_model(Ensemble([model, *others], [norm] * members).eval(), norm, info,
                                version="bench-ensemble", passes=passes)
    n_windows = [len(_starts(s.n, window, stride)) for s in seqs]
    est.estimate(seqs[:1])  # warm-up
    ens.estimate(seqs[:1])
    f = cfg.model.n_features
    times = interleaved({
        "alone": lambda: [est.estimate([s]) for s in seqs] and None,
        "batched": lambda: est.estimate(seqs) and None,
        "ekf": lambda: ekf_est.estimate(seqs) and None,
        "ensemble_batched": lambda: ens.estimate(seqs) and None,
        "model_alone": lambda: _forward_passes(model, n_windows, window, f, passes, False),
        "model_batched": lambda: _forward_passes(model, n_windows, window, f, passes, True)},
        repeats)
    s = summarise(times, "alone", "batched")
    e = summarise(times, "ensemble_batched", "batched")
    m = summarise(times, "model_alone", "model_batched")
    k = summarise(times, "batched", "ekf")
    speedup = s["alone_s"] / s["batched_s"]
    model_speedup = m["model_alone_s"] / m["model_batched_s"]
    total = sum(n_windows)
    return {
        "model": model_kind, "config": f"{model_kind}-small", "input_frame": frame,
        "sequences": len(seqs), "windows": total, "passes": passes,
        "torch_threads": torch.get_num_threads(), "repeats": repeats,
        "windows_per_s": round(total / s["batched_s"], 1),
        "floor_windows_per_s": round(total / s["alone_s"], 1),
        "model_windows_per_s": round(total / m["model_batched_s"], 1),
        "model_floor_windows_per_s": round(total / m["model_alone_s"], 1),
        "speedup": round(speedup, 2), "model_speedup": round(model_speedup, 2),
        "share": round(speedup / model_speedup, 3), "target_share": TARGET_INFER_SHARE,
        # batched, the estimator's time over its model's passes: what the heading filter,
        # the frames and the priors add
        "estimator_over_model": round(s["batched_s"] / m["model_batched_s"], 3),
        "target_speedup": round(TARGET_INFER_SHARE * model_speedup, 2),
        "batched_spread": s["batched_spread"], "floor_spread": s["alone_spread"],
        "model_spread": m["model_batched_spread"],
        "pair_speedup_median": s["pair_ratio_median"], "pair_speedup_spread": s["pair_ratio_spread"],
        # RUN-ekf (batched recursion, then the filter a sequence) against the single model's
        # batched recursion, the same windows, in the same run
        "ekf_windows_per_s": round(total / k["ekf_s"], 1),
        "ekf_over_single": round(k["batched_s"] / k["ekf_s"], 3), "ekf_spread": k["ekf_spread"],
        "ensemble_members": members,
        "ensemble_windows_per_s": round(total / e["ensemble_batched_s"], 1),
        "ensemble_over_single": round(e["ensemble_batched_s"] / s["batched_s"], 2),
        "ensemble_spread": e["ensemble_batched_spread"],
    }


def format_infer(r: dict[str, Any]) -> list[str]:
    ok = "meets" if r["share"] >= r["target_share"] else "MISSES"
    return [
        (f"infer {r['model']} ({r['config']}, {r['input_frame']} frame), {r['sequences']} "
         f"sequences, {r['windows']} windows, {r['passes']} passes a window, "
         f"{r['torch_threads']} threads; {r['repeats']} interleaved repeats, medians"),
        (f"  batched across sequences  {r['windows_per_s']:10.1f} windows/s  (spread "
         f"{r['batched_spread']:.2f})"),
        (f"  one sequence at a time    {r['floor_windows_per_s']:10.1f} windows/s  (spread "
         f"{r['floor_spread']:.2f})"),
        (f"  speed-up {r['speedup']:.2f}  (per round: median {r['pair_speedup_median']:.2f}, spread "
         f"{r['pair_speedup_spread']:.2f})"),
        (f"  floor: the model's forward passes alone, batched {r['model_windows_per_s']:.1f} "
         f"against {r['model_floor_windows_per_s']:.1f} windows/s one at a time: speed-up "
         f"{r['model_speedup']:.2f} (spread {r['model_spread']:.2f})"),
        (f"  batched, the estimator takes {r['estimator_over_model']:.2f}x its model's forward "
         "passes (the heading filter, frames and priors)"),
        (f"  share of the model's speed-up {r['share']:.2f}  ({ok} the target >= "
         f"{r['target_share']:g}, a speed-up >= {r['target_speedup']:.2f})"),
        (f"  RUN-ekf (the recursion, then the filter)  {r['ekf_windows_per_s']:.1f} windows/s  "
         f"(spread {r['ekf_spread']:.2f}): {r['ekf_over_single']:.2f}x the single model's rate"),
        (f"  ensemble of {r['ensemble_members']}, batched {r['ensemble_windows_per_s']:10.1f} "
         f"windows/s  ({r['ensemble_over_single']:.2f}x the single model's time; spread "
         f"{r['ensemble_spread']:.2f})"),
    ]
