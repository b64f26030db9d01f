"""The analysis on a real small LAMMPS run (the other stage's run_scene and scenes/tiny-chute.toml)."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from dem.analysis.fields import BinSpec, coarse_grain
from dem.particles.frames import ParticleFrames

SCENE = Path(__file__).resolve().parents[3] / "scenes" / "tiny-chute.toml"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    pytest.importorskip("lammps")
    from dem.simulation.run import run_scene
    from dem.simulation.scene import Scene

    data = tomllib.loads(SCENE.read_text())
    # Short phases: this test checks invariants of the analysis, not the steady state,
    # so it samples whatever the flow does (run.sample_unsteady) with per-atom stress.
    data["run"].update(flow_time=0.03, sample_time=0.03, sample_unsteady=True, steady_window=0.025)
    data["sampling"] = {"interval": 0.0015, "stress": True}
    out = tmp_path_factory.mktemp("tiny-run")
    record = run_scene(Scene.from_dict(data), out, progress=False)
    assert record.n_frames >= 10, record.reason
    return out


def test_c_integral_is_particle_volume(tiny_run):
    frames = ParticleFrames.open(tiny_run / "particles.h5")
    fm = coarse_grain(frames, BinSpec(n_blocks=4))
    vol = fm.meta["particle_volume"]
    assert fm.c_integral() == pytest.approx(vol, rel=5e-3)
    # what is missing is the part of grains pressed into the side walls (soft contacts)
    assert fm.meta["volume_outside_bins"] < 5e-3 * vol
    assert "P_con_zz" in fm.fields and np.nanmax(fm.fields["P_con_zz"]) > 0  # compression positive


def test_dem_pressure_carries_the_weight(tiny_run):
    # Normal to the bed the flow does not accelerate, so the binned DEM pressure
    # (kinetic + contact) must carry the weight above: p = rho g cos(theta) int c dz.
    from dem.analysis.measures import measure
    from dem.analysis.rheology import RheologySpec, analyse

    fm = coarse_grain(ParticleFrames.open(tiny_run / "particles.h5"), BinSpec(n_blocks=4))
    rh = analyse(fm, measure(fm), RheologySpec(centre_fraction=1.0))
    p = rh["profiles"]
    ratio = np.asarray(p["p_dem"]) / np.asarray(p["p_weight"])
    assert ratio.size >= 2
    assert np.all(np.abs(ratio - 1) < 0.25), ratio


def test_maps_converge_as_frames_are_added(tiny_run):
    frames = ParticleFrames.open(tiny_run / "particles.h5")
    n = frames.n_frames
    spec = dict(z_top=12 * 0.75e-3, n_blocks=2, stress=False)
    full = coarse_grain(frames, BinSpec(**spec))
    dist = []
    for k in (n // 4, n // 2, n):
        part = coarse_grain(frames, BinSpec(stop_time=float(frames.times[k - 1]), **spec))
        dist.append(float(np.sqrt(np.mean((part.fields["c"] - full.fields["c"]) ** 2))))
    assert dist[0] > dist[1] > dist[2] == 0.0


def test_analyze_command_on_the_run(tiny_run, capsys):
    from workflows.cli import main

    rc = main(["dem", "analyze", str(tiny_run), "--blocks", "4", "--quiet"])
    assert rc == 0
    assert (tiny_run / "coefficients.json").exists() and (tiny_run / "maps.png").exists()
    assert "r_U" in capsys.readouterr().out
