"""Measures on prescribed synthetic flows with known answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem.analysis.fields import BinSpec, coarse_grain
from dem.analysis.measures import PLATEAU_VERDICT, Coefficients, MeasureError, MeasureSpec, NoFlowError, measure
from dem.particles.frames import ParticleFrames

D = 1.0e-3


def _fields(tmp_path, synth, n_frames=4, **kw):
    sys_ = synth.make(**kw)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=n_frames)
    top = (max(kw.get("heights", [6])) + 3) * D
    return coarse_grain(ParticleFrames.open(path), BinSpec(z_top=top, n_blocks=2))


def test_shape_factors_against_analytic(tmp_path, synth):
    n, ny = 10, 10
    keep = np.linspace(0.6, 1.0, n)  # c varies over the depth (densest layer on top: a sharp surface)
    vprof = lambda x, z: (0.0, 0.4 * z / (n * D), 0.0)
    fm = _fields(tmp_path, synth, n_x=6, n_y=ny, heights=[n] * 6, keep=keep, velocity=vprof)
    co = measure(fm)
    ck = np.round(keep * ny) / ny * math.pi / 6
    vk = 0.4 * (np.arange(n) + 0.5) / n
    C, U = ck.mean(), vk.mean()
    assert co["h_mean"] == pytest.approx(n * D, rel=1e-11)
    assert co["C"] == pytest.approx(C, rel=1e-11)
    assert co["U"] == pytest.approx(U, rel=1e-11)
    assert co["alpha_cu"] == pytest.approx(np.mean(ck * vk) / (C * U), rel=1e-11)
    assert co["beta_cu"] == pytest.approx(np.mean(ck * vk ** 2) / (C * U ** 2), rel=1e-11)
    assert co["alpha_cu_centre"] == pytest.approx(co["alpha_cu"], rel=1e-11)
    assert co["Fr"] == pytest.approx(U / math.sqrt(9.81 * n * D), rel=1e-11)
    assert co["d_over_h"] == pytest.approx(0.1, rel=1e-11)
    # uniform width: no wall effect at all
    assert co["r_h"] == pytest.approx(1.0) and co["r_U"] == pytest.approx(1.0) and co["r_C"] == pytest.approx(1.0)


def test_linear_profile_matches_continuum_value(tmp_path, synth):
    # uniform c, v linear in z: beta_cu = 4/3 and alpha_cu = 1 in the continuum limit
    n = 12
    fm = _fields(tmp_path, synth, n_x=4, n_y=4, heights=[n] * 4, velocity=lambda x, z: (0.0, z / (n * D), 0.0))
    co = measure(fm)
    assert co["alpha_cu"] == pytest.approx(1.0, rel=1e-11)
    assert co["beta_cu"] == pytest.approx(4 / 3, rel=3e-3)  # discrete layers: 4/3 - 1/(3 n^2)
    assert co["beta_cu"] == pytest.approx(4 / 3 - 1 / (3 * n * n), rel=1e-11)


def test_wall_slowed_flow_ratios_and_lengths(tmp_path, synth):
    nx, ell = 24, 2.0
    xw = np.minimum(np.arange(nx) + 0.5, nx - np.arange(nx) - 0.5)  # distance from the nearest wall, in d
    heights = np.round(8 + 4 * (1 - np.exp(-xw / ell))).astype(int)
    V = 1 - 0.6 * np.exp(-xw / ell)

    def vprof(x, z):
        i = int(x / D)
        return (0.0, 0.3 * V[i] * (0.2 + z / (heights[i] * D)), 0.0)

    sys_ = synth.make(n_x=nx, n_y=4, heights=heights, velocity=vprof)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=40, noise=0.003)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(z_top=15 * D, n_blocks=10))
    co = measure(fm, MeasureSpec(plateau_tolerance=0.05))
    h = heights * D
    # the first columns, exactly (noise averages out of the depth sums only statistically)
    assert co["h_wall_column"] == pytest.approx(h[0], rel=1e-11)
    Iv = np.array([np.sum(0.3 * V[i] * (0.2 + (np.arange(heights[i]) + 0.5) / heights[i])) * D for i in range(nx)])
    U = Iv.sum() / h.sum()
    assert co["U"] == pytest.approx(U, rel=0.01)
    assert co["U_wall_column"] == pytest.approx(Iv[0] / h[0], rel=0.02)
    assert co["r_C"] == pytest.approx(1.0, rel=1e-11)  # c is pi/6 everywhere in the lattice
    # The column velocity is 0.21 V(x) m/s: the fitted layer has l = 2 d and
    # L_v = l ln(0.6 / 0.05) = 4.97 d; c is uniform: no wall layer at all (L_c = 0).
    assert co["l_v"] == pytest.approx(ell * D, rel=0.1)
    assert co.values["L_v"]["verdict"] == "plateau"
    assert co["L_v"] == pytest.approx(ell * math.log(0.6 / 0.05) * D, rel=0.1)
    assert abs(co["L_v"] - ell * math.log(12) * D) < 3 * co.stderr("L_v") + 0.02 * D
    assert co.wall_layer["v"]["p_value"] > 1e-3


def test_too_narrow_channel_says_so(tmp_path, synth):
    nx = 6
    xw = np.minimum(np.arange(nx) + 0.5, nx - np.arange(nx) - 0.5)
    V = 1 - 0.8 * np.exp(-xw / 10.0)  # the wall's influence reaches far past the centre
    sys_ = synth.make(n_x=nx, n_y=4, heights=[8] * nx,
                      velocity=lambda x, z: (0.0, V[int(x / D)] * (0.5 + z / (8 * D)), 0.0))
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=40, noise=0.003)
    co = measure(coarse_grain(ParticleFrames.open(path), BinSpec(z_top=11 * D, n_blocks=10)))
    assert co["L_v"] is None
    assert co.values["L_v"]["verdict"] == PLATEAU_VERDICT
    assert co.wall_layer["v"]["l"] > 5 * D  # fitted: the layer is wider than the channel's half-width


def test_coefficients_json_roundtrip(tmp_path, synth):
    fm = _fields(tmp_path, synth, n_x=4, n_y=4, heights=[6] * 4, velocity=lambda x, z: (0.0, 0.1 + z, 0.0))
    co = measure(fm, wall_time_per_sampled_second=100.0)
    out = co.save(tmp_path / "coefficients.json")
    data = json.loads(out.read_text())
    for name in ("h_wall", "h_mean", "U", "U_wall", "C", "C_wall", "r_h", "r_U", "r_C", "alpha_cu", "beta_cu",
                 "Fr", "d_over_h", "L_v", "L_c", "slope_deg"):
        assert set(data["coefficients"][name]) >= {"value", "stderr"}
    assert data["stderr_vs_time"]["wall_time"] == [100.0 * t for t in data["stderr_vs_time"]["sampled_time"]]
    back = Coefficients.load(out)
    assert back["U"] == pytest.approx(co["U"])


def test_no_flow_and_bad_spec(tmp_path, synth):
    fm = _fields(tmp_path, synth, n_x=4, n_y=4, heights=[6] * 4)
    with pytest.raises(NoFlowError, match="no flowing particles") as err:
        measure(fm)
    assert "\n" not in str(err.value)
    with pytest.raises(MeasureError, match="velocity_threshold"):
        MeasureSpec(velocity_threshold=0.0)
    with pytest.raises(MeasureError, match="surface_fraction"):
        MeasureSpec(surface_fraction=2.0)


def test_stderr_shrinks_with_sampled_time(tmp_path, synth):
    sys_ = synth.make(n_x=4, n_y=4, heights=[6] * 4, velocity=lambda x, z: (0.0, 0.2 + 50 * z, 0.0))
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=64, noise=0.05)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(z_top=9 * D, n_blocks=16))
    co = measure(fm)
    se = co.stderr_vs_time["U"]
    assert len(se) == 15 and co.stderr_vs_time["sampled_time"][-1] == pytest.approx(64e-3)
    assert np.mean(se[-4:]) < np.mean(se[:4])
    assert co.stderr("U") == pytest.approx(se[-1])
