"""train_run under torchrun: two CPU ranks (gloo) train one run, rank 0 writes one checkpoint."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from riotlog.ingest.pipeline import ingest
from riotlog.schemas import names
from riotlog.train import runs
from riotlog.train.config import RunConfig, builtin_config
from riotlog.train.models import build_model

from riotlog.lake import splits
from tests.helpers.raw import write_pair

WINDOW = 20


def tiny_config(path: Path) -> RunConfig:
    cfg = builtin_config("riot-small-body")
    cfg = RunConfig(dataclasses.replace(cfg.model, window=WINDOW, d_model=16, d_ff=32),
                    dataclasses.replace(cfg.train, batch_size=16, epochs_cycle1=1, epochs_cycle2=1, device="cpu"))
    path.write_text(json.dumps(cfg.to_dict()))
    return cfg


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("ddp")
    root, lake = tmp / "tree", tmp / "lake"
    for k in range(1, 7):
        write_pair(root, "handheld/data1", k, n=400, seed=k)
    ingest(root, lake, window=WINDOW, stride=10)
    splits.make_split(lake, "seq", builtin="by-sequence")
    return lake


def trainer_cmd(*args: str, nproc: int | None = None) -> list[str]:
    head = [sys.executable]
    if nproc is not None:
        head += ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(nproc)]
    return [*head, "-m", "riotlog", "train", *args]


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["OMP_NUM_THREADS"] = "1"
    e.pop("WORLD_SIZE", None)
    return e


def test_two_ranks_train_one_run(lake: Path, tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path / "tiny.json")
    r = subprocess.run(trainer_cmd("--lake", str(lake), "--split", "seq", "--model", "riot",
                                   "--config", str(tmp_path / "tiny.json"), "--name", "ddp", nproc=2),
                       capture_output=True, text=True, timeout=180, env=env(), check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert [p.name for p in runs.runs_dir(lake).iterdir()] == ["ddp"]
    d = runs.run_dir(lake, "ddp")
    assert sorted(p.name for p in d.iterdir()) == sorted(
        [names.RUN_BEST, names.RUN_CHECKPOINT, names.RUN_HISTORY, names.RUN_INFO])  # no temp files left
    info = json.loads((d / names.RUN_INFO).read_text())
    assert info["world_size"] == 2 and info["epochs"] == 2
    assert r.stdout.count("epoch 1/2") == 1  # rank 0 alone logs
    ckpt = torch.load(d / names.RUN_CHECKPOINT, weights_only=True)
    torch.manual_seed(cfg.train.seed)
    init = build_model(cfg.model).state_dict()
    trained = ckpt["model"]
    assert all(torch.isfinite(v).all() for v in trained.values())
    assert any(not torch.equal(init[k], v) for k, v in trained.items())
    n_batches = -(-info["n_train"] // cfg.train.batch_size)
    assert ckpt["step"] == 2 * (n_batches // 2)  # each rank took half the batches, every epoch


RANKS_AGREE = """
import gc
import sys
import torch
import torch.distributed as dist
import riotlog.train.trainer as tr
from riotlog.train.config import load_config

kept = {}
summary = tr._Trainer._summary


def keep(self):  # each rank's own model, at the end of training
    kept["model"] = self.model
    return summary(self)


tr._Trainer._summary = keep
dist.init_process_group("gloo")  # joined before train_run: it must leave the group alone
s = tr.train_run(sys.argv[1], "seq", "ariot", config=load_config(sys.argv[2]), name="ddp-ariot", log=None)
assert dist.is_initialized()
flat = torch.cat([p.detach().reshape(-1) for p in kept["model"].parameters()])
got = [torch.zeros_like(flat) for _ in range(dist.get_world_size())]
dist.all_gather(got, flat)
if dist.get_rank() == 0:
    print("AGREE" if all(torch.equal(g, got[0]) for g in got) else "DIFFER", s.epochs)
kept.clear()
gc.collect()  # the DDP wrappers live in reference cycles: freed now, while the group is there
dist.barrier()  # no rank leaves while another still talks to it
dist.destroy_process_group()
"""


def test_ranks_end_with_the_same_weights(lake: Path, tmp_path: Path) -> None:
    """ARIOT (attitude stage, then a frozen attitude network): DDP keeps the ranks' weights equal."""
    cfg = tiny_config(tmp_path / "tiny.json")
    ariot = builtin_config("ariot-small-body")
    model = dataclasses.replace(ariot.model, window=WINDOW, d_model=16, d_ff=32,
                                attitude=dataclasses.replace(ariot.model.attitude, d_model=8, d_ff=16))
    cfg = RunConfig(model, dataclasses.replace(cfg.train, epochs_attitude=1))
    (tmp_path / "ariot.json").write_text(json.dumps(cfg.to_dict()))
    script = tmp_path / "agree.py"
    script.write_text(RANKS_AGREE)
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                        str(script), str(lake), str(tmp_path / "ariot.json")],
                       capture_output=True, text=True, timeout=180, env=env(), check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "AGREE 3" in r.stdout, r.stdout  # rank 1 saw other batches: its gradients were averaged


def test_module_entry_turns_errors_into_one_line_and_exit_2(tmp_path: Path) -> None:
    r = subprocess.run(trainer_cmd("--lake", str(tmp_path / "nowhere"), "--split", "seq", "--model", "riot"),
                       capture_output=True, text=True, timeout=120, env=env(), check=False)
    assert r.returncode == 2
    assert r.stderr.startswith("riotlog: error: ") and r.stderr.count("\n") == 1


def test_close_frees_the_ddp_wrappers_while_the_group_is_there(tmp_path: Path) -> None:
    """A DDP wrapper sits in a reference cycle: left to the garbage collector it may be freed
    after the group is destroyed, or at interpreter shutdown, and abort the process. close()
    collects it first (the collector is off here, so nothing else would)."""
    import gc
    import weakref

    import torch.distributed as dist
    from riotlog.train.distributed import Distributed

    dist.init_process_group("gloo", init_method=(tmp_path / "store").as_uri(), rank=0,
                            world_size=1)
    enabled = gc.isenabled()
    gc.disable()
    try:
        d = Distributed(world=2)  # as a rank of a job whose group the caller made
        net = d.wrap(torch.nn.Linear(3, 3), torch.device("cpu"))
        net(torch.zeros(2, 3)).sum().backward()
        alive = weakref.ref(net)
        # the wrapper in a cycle: its reducer's hooks make one in a fresh process, but not
        # always once other tests have run in it, so the test makes its own
        cycle: list = [net]
        cycle.append(cycle)
        del net, cycle
        assert alive() is not None  # dropping the names does not free it
        d.close()
        assert alive() is None
        assert dist.is_initialized()  # not this process's group to leave
    finally:
        if enabled:
            gc.enable()
        dist.destroy_process_group()
