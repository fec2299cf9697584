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


__all__ = ["TARGET_INFER_SPEEDUP", "TARGET_LOADER_RATIO", "bench_infer", "bench_train", "format_infer",
           "format_result"]


# -- riotlog bench infer --------------------------------------------------------------------------

TARGET_INFER_SPEEDUP = 5.0


def bench_infer(feats: list, model_kind: str = "riot", *, passes: int = 3,
                seed: int = 0, repeats: int = DEFAULT_REPEATS) -> dict[str, Any]:
    """Recursive inference of sequences given as their (n, 9) IMU features (gyro, accel,
    mag), batched across sequences as ``riotlog infer`` does, and in the same run one
    sequence at a time (the floor), ``repeats`` times each, interleaved
    (:mod:`riotlog.timing`); the rates are of the medians.

    The model is the small configuration of ``model_kind`` with its initial weights: the
    time of a forward pass does not depend on what the weights are. Returns model,
    sequences, windows, windows_per_s (batched), floor_windows_per_s (one at a time),
    speedup and target_speedup, with the spreads of both sides and of each round's ratio.
    """
    import numpy as np
    import torch

    from riotlog.train.config import builtin_config
    from riotlog.train.data import NormStats
    from riotlog.train.estimator import _starts, recursive_estimate
    from riotlog.train.models import build_model

    cfg = builtin_config(f"{model_kind}-small")
    torch.manual_seed(seed)
    model = build_model(cfg.model).eval()
    window, stride = cfg.model.window, cfg.model.window // 2
    feats = [f[:, : cfg.model.n_features] for f in feats]  # the small configs take imu6
    x = np.concatenate(feats)
    norm = NormStats(cfg.train.features, tuple(x.mean(0).tolist()), tuple(x.std(0).tolist()))
    n_windows = sum(len(_starts(f.shape[0], window, stride)) for f in feats)
    recursive_estimate(model, norm, [feats[0][: window * 2]], window=window, stride=stride,
                       passes=passes)  # warm-up

    def batched() -> None:
        recursive_estimate(model, norm, feats, window=window, stride=stride, passes=passes)

    def alone() -> None:
        for f in feats:
            recursive_estimate(model, norm, [f], window=window, stride=stride, passes=passes)

    times = interleaved({"alone": alone, "batched": batched}, repeats)
    s = summarise(times, "alone", "batched")
    return {
        "model": model_kind, "config": f"{model_kind}-small", "sequences": len(feats),
        "windows": n_windows, "passes": passes, "torch_threads": torch.get_num_threads(),
        "repeats": repeats,
        "windows_per_s": round(n_windows / s["batched_s"], 1),
        "floor_windows_per_s": round(n_windows / s["alone_s"], 1),
        "speedup": round(s["alone_s"] / s["batched_s"], 2), "target_speedup": TARGET_INFER_SPEEDUP,
        "batched_spread": s["batched_spread"], "floor_spread": s["alone_spread"],
        "pair_speedup_median": s["pair_ratio_median"], "pair_speedup_spread": s["pair_ratio_spread"],
    }


def format_infer(r: dict[str, Any]) -> list[str]:
    ok = "meets" if r["speedup"] >= r["target_speedup"] else "MISSES"
    return [
        (f"infer {r['model']} ({r['config']}), {r['sequences']} sequences, {r['windows']} windows, "
         f"{r['passes']} passes a window, {r['torch_threads']} threads"),
        (f"  batched across sequences  {r['windows_per_s']:10.1f} windows/s  (median of "
         f"{r['repeats']}, spread {r['batched_spread']:.2f})"),
        (f"  one sequence at a time    {r['floor_windows_per_s']:10.1f} windows/s  (spread "
         f"{r['floor_spread']:.2f})"),
        (f"  speed-up {r['speedup']:.2f}  (per round: median {r['pair_speedup_median']:.2f}, spread "
         f"{r['pair_speedup_spread']:.2f}; {ok} the target >= {r['target_speedup']:g})"),
    ]
