"""Binning kernels and FieldMap on synthetic systems with known answers."""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from scipy import integrate

from dem.analysis import kernels
from dem.analysis.fields import BinSpec, FieldMap, FieldSpecError, coarse_grain
from dem.particles.frames import ParticleFrames

D = 1.0e-3  # the synthetic systems' diameter (tests/dem/conftest.py)


def _strip(c, lo, hi):
    lo, hi = np.clip(lo, -c, c), np.clip(hi, -c, c)
    if hi <= lo:
        return 0.0
    prim = lambda t: t * math.sqrt(max(c * c - t * t, 0.0)) + c * c * math.asin(max(-1.0, min(1.0, t / c)))
    return prim(hi) - prim(lo)


def test_rect_volume_against_quadrature():
    # Independent check: the chord-area integral in z is elementary; integrate it in x numerically.
    rng = np.random.default_rng(4)
    R = 1.0
    for _ in range(40):
        x1, x2 = np.sort(rng.uniform(-1.3, 1.3, 2))
        z1, z2 = np.sort(rng.uniform(-1.3, 1.3, 2))
        f = lambda x: _strip(math.sqrt(max(R * R - x * x, 0.0)), z1, z2)
        kinks = [p for z in (z1, z2) if abs(z) < 1 for p in (-math.sqrt(1 - z * z), math.sqrt(1 - z * z))]
        ref, _ = integrate.quad(f, x1, x2, points=[p for p in kinks + [-1, 1] if x1 < p < x2] or None,
                                limit=200, epsabs=1e-13)
        assert kernels.rect_volume(x1, x2, z1, z2, R) == pytest.approx(ref, abs=1e-10)
    assert kernels.rect_volume(-2, 2, -2, 2, R) == pytest.approx(4 / 3 * math.pi, rel=1e-14)
    assert kernels.rect_volume(-2, 2, 0.0, 0.3, R) == pytest.approx(math.pi * (0.3 - 0.3 ** 3 / 3), rel=1e-13)


def test_lattice_c_exact_including_wall_bins(tmp_path, synth):
    # Bins of 0.75 d across the width do not align with the lattice: each bin's c
    # follows from the spherical-slab fraction alone (z bins are aligned).
    sys_ = synth.make(n_x=6, n_y=5, heights=[4] * 6)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=4)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(bin_width=0.75 * D, bin_height=D, z_top=6 * D, n_blocks=2))
    R = D / 2
    xe = fm.x_edges
    expected = np.zeros(xe.size - 1)
    for i in range(6):
        xc = (i + 0.5) * D
        for b in range(xe.size - 1):
            expected[b] += kernels.slab_fraction(xe[b] - xc, xe[b + 1] - xc, R)
    # per lattice layer and per unit length along y: (sites per d of y = 1) * V_sphere / (dx dz d)
    expected *= (math.pi / 6 * D ** 3) / (fm.dx * D * D)
    np.testing.assert_allclose(fm.fields["c"][:, :4], np.repeat(expected[:, None], 4, 1), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(fm.fields["c"][:, 4:], 0.0, atol=1e-15)
    assert fm.c_integral() == pytest.approx(fm.meta["particle_volume"], rel=1e-10)


def test_random_spheres_c_integral_and_wall_geometry(tmp_path, synth):
    # Random positions (overlaps allowed): the integral of c is the particle volume
    # for any bins, including bins cut by the walls, the base and a y window.
    rng = np.random.default_rng(2)
    sys_ = synth.make(n_x=8, n_y=8, heights=[5] * 8)
    n = sys_.position.shape[0]
    sys_.position[:] = np.column_stack([rng.uniform(D / 2, 7.5 * D, n), rng.uniform(0, 8 * D, n),
                                        rng.uniform(D / 2, 4.5 * D, n)])
    sys_.radius[:] = rng.uniform(0.35, 0.5, n) * D
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=3)
    frames = ParticleFrames.open(path)
    for spec in (BinSpec(bin_width=0.8 * D, bin_height=0.6 * D, n_blocks=3),
                 BinSpec(bin_width=2 * D, bin_height=1.3 * D, n_blocks=3)):
        fm = coarse_grain(frames, spec)
        assert fm.c_integral() == pytest.approx(fm.meta["particle_volume"], rel=1e-10)
        assert fm.meta["volume_outside_bins"] < 1e-12 * fm.meta["particle_volume"]
    # A window excluding 3 d of the 8 d length: the volume inside is counted exactly.
    fm = coarse_grain(frames, BinSpec(exclude_y=(2 * D, 5 * D), n_blocks=3))
    assert fm.y_window == pytest.approx((5 * D, 10 * D))
    vol_in = 0.0
    for fr in frames.iter_frames():
        for (x, y, z), r in zip(fr.position, frames.radius):
            yy = (y - 5 * D) % (8 * D)
            f = kernels.slab_fraction(-yy, 5 * D - yy, r) + kernels.slab_fraction(8 * D - yy, 13 * D - yy, r) \
                + kernels.slab_fraction(-yy - 8 * D, -3 * D - yy, r)
            vol_in += f * 4 / 3 * math.pi * r ** 3
    assert fm.c_integral() == pytest.approx(vol_in / 3, rel=1e-10)


def test_velocity_temperature_and_errors(tmp_path, synth):
    vprof = lambda x, z: (0.0, 0.5 * z / (6 * D), 0.0)
    sys_ = synth.make(n_x=4, n_y=6, heights=[6] * 4, velocity=vprof)
    sigma = 0.02
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=60, noise=sigma, seed=1)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(z_top=6 * D, n_blocks=6))
    zc = fm.z_centres
    v_exact = 0.5 * zc / (6 * D)
    se_true = sigma / math.sqrt(60 * 6)  # 6 particles per bin and frame, independent noise
    diff = fm.fields["v"] - v_exact[None, :]
    assert 0.5 * se_true < np.sqrt(np.mean(diff ** 2)) < 1.5 * se_true
    assert 0.6 * se_true < np.median(fm.stderr["v"]) < 1.4 * se_true
    assert np.nanmean(fm.fields["T"]) == pytest.approx(sigma ** 2, rel=0.05)
    np.testing.assert_allclose(fm.fields["c"], math.pi / 6, rtol=1e-10)
    assert fm.sampled_time == pytest.approx(60 * 1e-3)


def test_camera_plane_fraction(tmp_path, synth):
    # Plane through the centres of the first lattice column: a square lattice of
    # discs of diameter d at spacing d covers pi/4 of the plane.
    sys_ = synth.make(n_x=4, n_y=6, heights=[5] * 4)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=3)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(z_top=7 * D, n_blocks=3, camera_offset=D / 2))
    np.testing.assert_allclose(fm.fields["c2d_wall"][:5], math.pi / 4, rtol=1e-9)
    np.testing.assert_allclose(fm.fields["c3d_wall"][:5], 0.74 * (math.pi / 4 / 0.906) ** 1.5, rtol=1e-9)
    np.testing.assert_allclose(fm.fields["c2d_wall"][5:], 0.0, atol=1e-8)


def test_stress_binning(tmp_path, synth):
    sys_ = synth.make(n_x=4, n_y=6, heights=[4] * 4)
    s0 = -1e-9  # Pa m^3 per particle, LAMMPS sign (compression negative)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=4,
                           stress=lambda pos: np.tile([s0, s0, 2 * s0, 0, 0, 0.5 * s0], (len(pos), 1)))
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(z_top=4 * D, n_blocks=2))
    # one particle per d^3 bin volume per unit length: P = -s0 / d^3
    np.testing.assert_allclose(fm.fields["P_con_zz"], -2 * s0 / D ** 3, rtol=1e-10)
    np.testing.assert_allclose(fm.fields["P_con_yz"], -0.5 * s0 / D ** 3, rtol=1e-10)
    np.testing.assert_allclose(fm.fields["P_kin_zz"], 0.0, atol=1e-20)


def test_maps_converge_and_memory_is_per_block(tmp_path, synth):
    vprof = lambda x, z: (0.0, 0.3, 0.0)
    sys_ = synth.make(n_x=4, n_y=6, heights=[4] * 4, velocity=vprof)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=80, noise=0.05)
    frames = ParticleFrames.open(path)
    err = []
    for stop in (20, 80):
        fm = coarse_grain(frames, BinSpec(stop_time=(stop - 1) * 1e-3, n_blocks=4, z_top=4 * D))
        err.append(np.nanmean(np.abs(fm.fields["v"][:, :4] - 0.3)))
        assert fm.blocks["v"].shape[0] == 4
    assert err[1] < err[0]


def test_fields_h5_roundtrip(tmp_path, synth):
    sys_ = synth.make(n_x=4, n_y=4, heights=[3] * 4, velocity=lambda x, z: (0, z, 0))
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=4, noise=0.01)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(n_blocks=2))
    out = fm.save(tmp_path / "fields.h5")
    assert not (tmp_path / "fields.h5.tmp").exists()
    with h5py.File(out) as f:
        for name in ("x_edges", "z_edges", "c", "c_stderr", "u", "v", "w", "T", "T_stderr", "v_stderr"):
            assert name in f
        assert f.attrs["frames_used"] == 4
    back = FieldMap.load(out)
    np.testing.assert_array_equal(back.fields["v"], fm.fields["v"])
    np.testing.assert_array_equal(back.stderr["c"], fm.stderr["c"])
    assert back.geometry == fm.geometry and back.n_frames == 4


def test_bad_requests_one_line(tmp_path, synth):
    sys_ = synth.make(n_x=4, n_y=6, heights=[3] * 4)
    frames = ParticleFrames.open(synth.write(tmp_path / "p.h5", sys_, n_frames=4))
    cases = [
        (BinSpec(bin_width=0.2 * D, n_blocks=2), "thinner than"),
        (BinSpec(exclude_y=(0, 6 * D), n_blocks=2), "less than one diameter"),
        (BinSpec(exclude_y=(-20 * D, -19 * D), n_blocks=2), "outside the box"),
        (BinSpec(n_blocks=10), "at least as many frames"),
        (BinSpec(start_time=5.0, n_blocks=2), "no frames in the time window"),
        (BinSpec(stress=True, n_blocks=2), "no per-atom stress"),
        (BinSpec(types=(7,), n_blocks=2), "no particle of those types"),
    ]
    for spec, msg in cases:
        with pytest.raises(FieldSpecError, match=msg) as err:
            coarse_grain(frames, spec)
        assert "\n" not in str(err.value)
    with pytest.raises(FieldSpecError, match="n_blocks"):
        BinSpec(n_blocks=1)
    with pytest.raises(FieldSpecError, match="no such fields file"):
        FieldMap.load(tmp_path / "none.h5")


def test_weir_region_is_excluded_by_default(tmp_path, synth):
    sys_ = synth.make(n_x=4, n_y=20, heights=[5] * 4)
    sys_.scene["channel"].update(weir_height=2, weir_thickness=2)
    fm = coarse_grain(ParticleFrames.open(synth.write(tmp_path / "p.h5", sys_, n_frames=3)), BinSpec(n_blocks=3))
    # block at y in (17 d, 19 d) (one diameter short of the boundary), 5 d either side left out
    assert fm.y_window == pytest.approx((4 * D, 12 * D))
    assert fm.c_integral() == pytest.approx(0.4 * fm.meta["particle_volume"], rel=1e-9)


def test_bins_that_miss_the_material_are_refused(tmp_path, synth):
    frames = ParticleFrames.open(synth.write(tmp_path / "p.h5", synth.make(n_x=4, n_y=4, heights=[6] * 4), n_frames=2))
    with pytest.raises(FieldSpecError, match="lies outside the bins"):
        coarse_grain(frames, BinSpec(z_top=3 * D, n_blocks=2))


def test_periodic_width_wraps_bins(tmp_path, synth):
    sys_ = synth.make(n_x=5, n_y=4, heights=[3] * 5)
    sys_.scene["walls"]["side_walls"] = False
    sys_.position[:, 0] = (sys_.position[:, 0] + 0.37 * D) % (5 * D)  # spheres straddle x = 0 and x = W
    fm = coarse_grain(ParticleFrames.open(synth.write(tmp_path / "p.h5", sys_, n_frames=2)),
                      BinSpec(z_top=5 * D, n_blocks=2))
    np.testing.assert_allclose(fm.fields["c"][:, :3], math.pi / 6, rtol=1e-8)
    assert fm.c_integral() == pytest.approx(fm.meta["particle_volume"], rel=1e-10)
    assert "c2d_wall" not in fm.fields  # no side wall, no camera


def test_linear_shear_without_fluctuations_has_zero_temperature(tmp_path, synth):
    # Prescribed v = gamma_dot z with no fluctuation: every grain moves with the local mean at its
    # own height, so T must vanish to round-off (about the bin mean it would be (gamma_dot dz)^2/12
    # spread over the grains of a bin). Bins of 1.5 d cut the spheres at arbitrary heights.
    gamma_dot = 200.0  # 1/s
    vprof = lambda x, z: (0.0, gamma_dot * z, 0.0)  # noqa: E731
    sys_ = synth.make(n_x=6, n_y=6, heights=[8] * 6, velocity=vprof)
    path = synth.write(tmp_path / "p.h5", sys_, n_frames=6)
    fm = coarse_grain(ParticleFrames.open(path), BinSpec(bin_width=D, bin_height=1.5 * D, z_top=9 * D, n_blocks=2))
    T = fm.fields["T"][np.isfinite(fm.fields["T"])]
    v_scale = gamma_dot * 8 * D
    assert T.size > 20 and np.max(T) < 1e-24 * v_scale ** 2 + 1e-28
