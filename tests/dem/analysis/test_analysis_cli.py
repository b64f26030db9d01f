"""``granflow dem analyze`` end to end on a synthetic run folder, and its one-line errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from workflows.cli import main

D = 1.0e-3


@pytest.fixture
def run_dir(tmp_path, synth):
    nx = 10
    xw = np.minimum(np.arange(nx) + 0.5, nx - np.arange(nx) - 0.5)
    V = 1 - 0.5 * np.exp(-xw / 1.5)
    sys_ = synth.make(n_x=nx, n_y=5, heights=[8] * nx,
                      velocity=lambda x, z: (0.0, V[int(x / D)] * (0.1 + z / (8 * D)), 0.0))
    synth.write(tmp_path / "particles.h5", sys_, n_frames=12, noise=0.01)
    (tmp_path / "run.json").write_text(json.dumps({"phases": {"sample": {"time": 0.012, "wall_time": 1.2}}}))
    return tmp_path


def test_analyze_writes_everything(run_dir, capsys):
    out = run_dir / "analysis"
    assert main(["dem", "analyze", str(run_dir), "--out", str(out), "--blocks", "3", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "r_U" in text and "alpha_cu" in text
    for name in ("fields.h5", "coefficients.json", "maps.png", "profiles.png", "flow_depth.png"):
        assert (out / name).exists(), name
    data = json.loads((out / "coefficients.json").read_text())
    assert data["coefficients"]["h_mean"]["value"] == pytest.approx(8 * D)
    assert data["stderr_vs_time"]["wall_time"][-1] == pytest.approx(100 * data["stderr_vs_time"]["sampled_time"][-1])
    assert data["rheology"]["fit_mu_I"]["converged"] is False
    assert not list(out.glob("*.tmp*"))


@pytest.mark.parametrize("args, message", [
    (["--bin-width", "0.1"], "thinner than 0.5 particle diameters"),
    (["--blocks", "50"], "needs at least as many frames"),
    (["--exclude-y", "-40", "-39"], "outside the box"),
    (["--velocity-threshold", "0"], "velocity_threshold"),
    (["--stress", "yes"], "no per-atom stress"),
])
def test_bad_input_is_one_line(run_dir, capsys, args, message):
    assert main(["dem", "analyze", str(run_dir), "--quiet", "--no-figures"] + args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("granflow: error:") and message in err and "\n" not in err


def test_missing_and_truncated_files(tmp_path, run_dir, capsys):
    assert main(["dem", "analyze", str(tmp_path / "nothing")]) == 2
    assert "no such run folder" in capsys.readouterr().err
    data = (run_dir / "particles.h5").read_bytes()
    bad = tmp_path / "trunc"
    bad.mkdir()
    (bad / "particles.h5").write_bytes(data[: len(data) // 4])
    assert main(["dem", "analyze", str(bad)]) == 2
    assert "granflow: error:" in capsys.readouterr().err


def test_no_flow(tmp_path, synth, capsys):
    synth.write(tmp_path / "particles.h5", synth.make(n_x=4, n_y=4, heights=[5] * 4), n_frames=4)
    assert main(["dem", "analyze", str(tmp_path), "--blocks", "2", "--quiet", "--no-figures"]) == 2
    assert "no flowing particles" in capsys.readouterr().err
