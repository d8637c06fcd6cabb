"""Checkpoints load validated and never unpickle; the NumPy export matches torch."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from teleguide.learn import checkpoint
from teleguide.learn.calibration import Calibration, calibrate
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import NumpyModel
from teleguide.learn.networks import Model


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    config = LearnConfig(hidden=48, depth=3, chunk_frames=0)  # the model below has none
    model = Model(20, 6, 48, 3, config.q_bound)
    model.norm.fit(torch.randn(500, 20) * 3 + 1, torch.rand(500, 6) * 4 - 1)
    info = checkpoint.model_info(config, 20, 6, dataset={"fingerprint": "x"})
    checkpoint.save(tmp_path, model, info, Calibration(-5.0, 12.0, 0.6))
    return tmp_path, model


def test_round_trip_and_contents(saved):
    path, model = saved
    loaded, info, calibration = checkpoint.load(path)
    assert calibration == Calibration(-5.0, 12.0, 0.6)
    assert info["learn"]["hidden"] == 48 and "torch" in info["versions"]
    for key, value in model.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value, rtol=0, atol=0)
    assert sorted(p.name for p in path.iterdir()) == [
        "calibration.json",
        "config.json",
        "model.safetensors",
    ]


def test_wrong_shapes_and_corrupt_files_are_clear_errors(saved):
    path, _ = saved
    tensors = load_file(str(path / "model.safetensors"))
    tensors["actor.net.0.weight"] = tensors["actor.net.0.weight"][:, :5].contiguous()
    save_file(tensors, str(path / "model.safetensors"))
    with pytest.raises(checkpoint.CheckpointError, match=r"actor\.net\.0\.weight has shape"):
        checkpoint.load(path)
    (path / "model.safetensors").write_bytes(b"\x80\x04pickle? no")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable safetensors"):
        checkpoint.load(path)
    (path / "calibration.json").write_text(json.dumps({"q_min": 1, "q_max": 0, "tau": 0.5}))
    with pytest.raises(checkpoint.CheckpointError, match="calibration"):
        checkpoint.load(path)


@pytest.mark.parametrize("batch", [1, 7, 256])
def test_numpy_forward_matches_torch(saved, batch):
    path, model = saved
    bundle = NumpyModel.load(path)
    g = torch.Generator().manual_seed(batch)
    s = torch.randn(batch, 20, generator=g) * 4  # some outside the training range
    a = torch.rand(batch, 6, generator=g) * 6 - 2
    q, p = model.score(s, a)
    q_np, p_np = bundle.score(s.numpy(), a.numpy())
    np.testing.assert_allclose(q_np, q.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(p_np, p.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(bundle.act(s.numpy()), model.act(s).numpy(), rtol=1e-5, atol=1e-5)


def test_export_path_does_not_import_torch():
    import subprocess
    import sys

    code = (
        "import sys; import teleguide.learn.export; "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_calibration_from_scores():
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.normal(10, 2, 900), rng.normal(-10, 2, 100)])
    success = np.arange(1000) < 900
    cal = calibrate(q, success, 0.02, 0.98, 0.05)
    assert cal.q_min < -8 and cal.q_max > 12
    wins = cal.normalise(q[success])
    assert np.mean(wins < cal.tau) == pytest.approx(0.05, abs=0.01)
    assert cal.normalise(np.array([-1e9, 1e9])).tolist() == [0.0, 1.0]
