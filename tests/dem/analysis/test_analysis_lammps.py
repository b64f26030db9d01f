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


def test_f0_inputs_match_their_definitions_from_the_particles(tiny_run):
    # The f0 fit's inputs on a real run, recomputed here from the particles with plain numpy:
    # c(z) from sphere-slab volumes, the contact stress from the per-particle stress x volume
    # shared by the same volumes; with all columns averaged these are slab totals.
    import math
    import warnings

    from dem.analysis.measures import measure
    from dem.analysis.rheology import RheologySpec, analyse, f1, f2

    frames = ParticleFrames.open(tiny_run / "particles.h5")
    fm = coarse_grain(frames, BinSpec(n_blocks=4))
    rh = analyse(fm, measure(fm), RheologySpec(centre_fraction=1.0, exclude_base=0.0, exclude_surface=0.0))
    assert rh["stress_source"] == "dem"
    prof = rh["profiles"]
    geo = fm.geometry
    free = frames.types == 1
    R = frames.radius[free]
    ze = fm.z_edges
    n_bins = ze.size - 1
    c = np.zeros(n_bins)
    s_con = np.zeros((n_bins, 6))
    for fr in frames.iter_frames():
        zc = fr.position[free, 2]
        for k in range(n_bins):
            a = np.clip(ze[k] - zc, -R, R)
            b = np.clip(ze[k + 1] - zc, -R, R)
            share = math.pi * (R * R * (b - a) - (b ** 3 - a ** 3) / 3)  # sphere volume in the slab
            c[k] += share.sum()
            s_con[k] += (share / (4 / 3 * math.pi * R ** 3)) @ fr.stress[free]
    slab = geo.width * geo.length * fm.dz * frames.n_frames
    c /= slab
    p_con, tau_con = -s_con[:, 2] / slab, s_con[:, 5] / slab  # compression positive; tau = -sigma_yz
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # empty bins above the flow
        kin = {q: np.nanmean(fm.fields["P_kin_" + q], axis=0) for q in ("zz", "yz")}
    rows = np.searchsorted(fm.z_centres, np.asarray(prof["z"]))
    rho = geo.density
    np.testing.assert_allclose(prof["c"], c[rows], rtol=5e-3)
    np.testing.assert_allclose(prof["p_over_rho"], (p_con[rows] + kin["zz"][rows]) / rho, rtol=5e-3)
    np.testing.assert_allclose(prof["tau_over_rho"], (tau_con[rows] - kin["yz"][rows]) / rho, rtol=5e-3, atol=1e-6)
    # ... and the dimensionless inputs are those stresses over rho_s d^2 gamma_dot^2
    d, e = geo.diameter, geo.restitution
    gd, T = np.asarray(prof["dvdz"]), np.asarray(prof["T"])
    np.testing.assert_allclose(prof["p_star"], np.asarray(prof["p_over_rho"]) / (d * gd) ** 2, rtol=1e-12)
    np.testing.assert_allclose(prof["fo_p"], f1(c[rows], e) * T / np.asarray(prof["p_over_rho"]), rtol=2e-2)
    np.testing.assert_allclose(prof["fo_tau"], f2(c[rows], e) * np.sqrt(T) * d * gd / np.asarray(prof["tau_over_rho"]),
                               rtol=2e-1)
    assert np.all(np.asarray(prof["p_over_rho"]) > 0)


def test_wall_ratios_do_not_depend_on_the_bin_width(tiny_run):
    # The wall values come from strips one diameter wide whatever the bins; r_h, r_U, r_C must
    # move by less than their standard error between bins of d/2 and 2 d across the width.
    from dem.analysis.measures import measure

    frames = ParticleFrames.open(tiny_run / "particles.h5")
    d = frames.scene["particles"]["diameter"]
    got = {}
    for width in (0.5, 1.0, 2.0):
        co = measure(coarse_grain(frames, BinSpec(bin_width=width * d, bin_height=d, n_blocks=5, stress=False)))
        got[width] = {k: (co[k], co.stderr(k)) for k in ("r_h", "r_U", "r_C")}
    for k in ("r_h", "r_U", "r_C"):
        # from d/2 to 2 d, against the larger of the two standard errors; and each against bins of d
        move = abs(got[2.0][k][0] - got[0.5][k][0])
        assert move < max(got[0.5][k][1], got[2.0][k][1]), (k, got)
        for w in (0.5, 2.0):
            assert abs(got[w][k][0] - got[1.0][k][0]) < got[1.0][k][1], (k, w, got)


def test_rheology_without_a_usable_bin_says_so(tiny_run):
    # a layer a few grains deep (the stop-law campaign's 3 d layers) can leave no bin between the
    # excluded base and surface bands: the f_o profiles are then unavailable with a reason, not
    # empty arrays (whose figure crashed the job's analysis)
    from dem.analysis.measures import measure
    from dem.analysis.rheology import RheologySpec, analyse

    fm = coarse_grain(ParticleFrames.open(tiny_run / "particles.h5"), BinSpec(n_blocks=4))
    co = measure(fm)
    d = fm.geometry.diameter
    depth = float(np.mean(np.asarray(co.profiles["z_surface"], float) - np.asarray(co.profiles["z_bed"], float))) / d
    band = 0.5 * depth - 0.01          # leaves a range 0.02 d wide, narrower than a bin
    rh = analyse(fm, co, RheologySpec(centre_fraction=1.0, exclude_base=band, exclude_surface=band))
    assert rh["available"] is False
    assert rh["reason"].startswith("no bin between")
