"""``riotlog attention``: the weights are the ones the forward pass uses, the windows are the
ones asked for, ARIOT shows both networks, a GRU is refused, PNGs open, and the image
channel lands in the log beside everything it held, readable by the MCAP reader."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from riotlog.schemas import channels as ch
from riotlog.schemas import names
from riotlog.train import attention
from riotlog.train.models import MultiHeadAttention
from riotlog.train.trainer import train_run

from riotlog.app import attention as app_attention
from riotlog.app.cli import main
from riotlog.errors import RiotlogError
from riotlog.lake import logs
from riotlog.view import layout
from tests.helpers.training import STRIDE, WINDOW, make_lake, tiny


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    lake = make_lake(tmp_path_factory.mktemp("attention"), n_seq=4)
    for kind, cfg in (("riot", tiny(epochs_cycle2=0)),
                      ("ariot", tiny("ariot", epochs_attitude=1, epochs_cycle2=0)),
                      ("gru", tiny("gru", epochs_cycle2=0))):
        train_run(lake, "seq", kind, config=cfg, name=kind, log=None)
    return lake


def _log(lake: Path, tmp_path: Path) -> Path:
    """A copy of a log inside a copy of nothing else: the lake is given with --lake."""
    src = sorted((lake / names.LAKE_LOGS).glob("*.mcap"))[0]
    dst = tmp_path / src.name
    shutil.copy(src, dst)
    return dst


@pytest.mark.parametrize("causal", [False, True], ids=["bidirectional", "causal"])
def test_weights_are_those_of_the_forward_pass(causal):
    torch.manual_seed(0)
    mha = MultiHeadAttention(16, 2, 0.0).eval()
    x = torch.randn(3, 12, 16)
    w = mha.weights(x, x, causal)  # (B, H, T, T)
    assert torch.allclose(w.sum(-1), torch.ones(3, 2, 12), atol=1e-6)
    if causal:
        assert torch.all(w.triu(1) == 0)
    v = mha.kv_proj(x).split(16, dim=2)[1].view(3, 12, 2, 8).transpose(1, 2)
    y = (w @ v).transpose(1, 2).reshape(3, 12, 16)
    assert torch.allclose(mha.out_proj(y), mha(x, x, causal), atol=1e-5)


def test_riot_maps_of_the_windows_asked_for(lake, tmp_path):
    log = _log(lake, tmp_path)
    found, info = attention.attention(lake, "riot", log, [0.0, 0.55, 1.0])
    # windows of 20 every 10 samples (10 ms): 0.55 s is in the window starting at sample 50
    assert [w.start for w in found] == [0, 50, 100]
    assert [w.t_ns - found[0].t_ns for w in found] == [0, 500_000_000, 1_000_000_000]
    assert [w.t_s for w in found] == [0.0, 0.5, 1.0]  # from the first sample, not the log's clock
    cfg = info.config["model"]
    for w in found:
        m = w.maps[attention.NETWORK_POSITION]
        assert list(w.maps) == [attention.NETWORK_POSITION]
        assert m.shape == (cfg["n_encoder_layers"], cfg["n_heads"], WINDOW, WINDOW)
        assert np.allclose(m.sum(-1), 1, atol=1e-5)
    # different inputs, different maps
    a, b = (found[i].maps[attention.NETWORK_POSITION] for i in (0, 2))
    assert not np.allclose(a, b)


def test_ariot_shows_its_attitude_network_too(lake, tmp_path):
    found, info = attention.attention(lake, "ariot", _log(lake, tmp_path), [1.0])
    (w,) = found
    assert list(w.maps) == [attention.NETWORK_ATTITUDE, attention.NETWORK_POSITION]
    att = info.config["model"]["attitude"]
    assert w.maps[attention.NETWORK_ATTITUDE].shape[:2] == (att["n_encoder_layers"], att["n_heads"])


def test_gru_and_bad_times_are_refused_in_one_line(lake, tmp_path, capsys):
    log = _log(lake, tmp_path)
    out = tmp_path / "out"
    assert main(["attention", "gru", "--log", str(log), "--lake", str(lake),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "GRU" in err and "no attention" in err
    assert not out.exists()
    with pytest.raises(RiotlogError, match="outside the sequence") as e:
        app_attention.run("riot", log, lake=lake, at=[9999.0], out=out)
    assert "\n" not in str(e.value) and "9999" in str(e.value)
    with pytest.raises(RiotlogError, match="no such log") as e:
        app_attention.run("riot", tmp_path / "none.mcap", lake=lake)
    assert "\n" not in str(e.value) and str(tmp_path / "none.mcap") in str(e.value)


def test_pngs_and_the_image_channel_in_the_log(lake, tmp_path, capsys):
    log = _log(lake, tmp_path)
    out = tmp_path / "png"
    assert main(["attention", "ariot", "--log", str(log), "--lake", str(lake), "--out", str(out),
                 "--into-log"]) == 0
    pngs = sorted(out.glob("*.png"))
    assert [p.name.rsplit("-", 1)[1] for p in pngs] == ["attitude.png", "position.png"]
    for p in pngs:
        img = Image.open(p)
        assert img.format == "PNG" and img.size[0] > 300
    contents = logs.read_all(log)
    topic = names.topic_est_attention("ariot")
    msgs = contents.topic(topic)
    assert msgs.schema.name == names.SCHEMA_COMPRESSED_IMAGE
    seq_n = len(contents.topic(names.TOPIC_IMU).data)
    starts = list(range(0, seq_n - WINDOW + 1, STRIDE))
    if starts[-1] + WINDOW < seq_n:
        starts.append(seq_n - WINDOW)
    t0 = min(contents.topic(names.TOPIC_IMU).log_time)  # the recording's own clock
    assert list(msgs.log_time) == [t0 + s * names.SYN_PERIOD_NS for s in starts]
    decode = ch.decoder(msgs.schema.name, msgs.schema.data)
    first = decode(msgs.data[0])
    assert first.format == names.IMAGE_FORMAT_PNG and first.frame_id == names.frame_est("ariot")
    assert Image.open(io.BytesIO(first.data)).size[0] > 2 * WINDOW
    # every channel the log had is still there with all its messages
    original = logs.read_all(sorted((lake / names.LAKE_LOGS).glob("*.mcap"))[0])
    for c in original.channels.values():
        assert contents.topic(c.channel.topic).data == c.data
    meta = next(m for m in contents.metadata if m.name == names.METADATA_ATTENTION)
    assert meta.metadata["networks"] == "attitude,position"
    assert capsys.readouterr().out.count("wrote") == 3


def test_layout_image_panel(tmp_path):
    lay = layout.build_layout(["v1"], attention=["v1"])
    panels = [v for k, v in lay["configById"].items() if k.startswith("Image!")]
    assert [p["imageMode"]["imageTopic"] for p in panels] == [names.topic_est_attention("v1")]
    assert json.dumps(lay["layout"]).count("Image!") == 1
    assert main(["layout", "--version", "v1", "--attention", "v1", str(tmp_path / "l.json")]) == 0
    assert "Image!" in (tmp_path / "l.json").read_text()
