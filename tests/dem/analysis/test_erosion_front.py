"""The erosion front of a tilted deep layer, on particle files whose front is known by construction."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem.analysis.erosion_front import arrest, front_speeds, interface_heights, velocity_profiles
from dem.particles.frames import ParticleFrames
from dem.particles.writer import ParticleWriter

D = 0.75e-3
G = 9.81


def _layer(path, rate, depth_d=20.0, shear=None, noise=0.0, seed=0, frames=60, dt=0.01, t0=0.0, start=None, profile=None):
    """A particles.h5 of a 10 x 10 d layer on a one-grain frozen base (type 2): grains on a jittered
    lattice, at rest below the front z_f(t) = (depth - 1 d) - rate (t - start) (height above the base
    top; the front starts at the first frame, t0, unless ``start`` is given; or u = profile(h, t)) and
    moving downslope (along y) at shear (z - z_f) above it, plus Gaussian velocity noise of ``noise`` m/s."""
    rng = np.random.default_rng(seed)
    shear = shear if shear is not None else 0.01 * math.sqrt(G * D) / (2 * D)   # 1 % of sqrt(gd) 2 d above z_f
    n_side = 10
    xy = (np.stack(np.meshgrid(np.arange(n_side), np.arange(n_side)), -1).reshape(-1, 2) + 0.5) * D
    layers = int(round(depth_d / 0.5))
    base = np.column_stack([xy, np.full(len(xy), 0.5 * D)])
    grains = []
    for k in range(layers):          # two grains per lattice site and diameter of depth (a dense column)
        z = D + (k + 0.5) * 0.5 * D
        grains.append(np.column_stack([xy + rng.uniform(-0.2, 0.2, xy.shape) * D, np.full(len(xy), z)]))
    pos = np.vstack([base] + grains)
    types = np.r_[np.full(len(base), 2), np.ones(len(pos) - len(base), int)]
    radius = np.full(len(pos), 0.5 * D)
    scene = {"name": "synthetic", "particles": {"diameter": D}, "channel": {"base": "rough"}}
    with ParticleWriter(path, ids=np.arange(1, len(pos) + 1), radius=radius, types=types,
                        scene_json=json.dumps(scene), lammps_version="synthetic",
                        box=np.array([[0, n_side * D], [0, n_side * D], [0, (depth_d + 2) * D]]),
                        periodic=(True, True, False)) as w:
        for i in range(frames):
            t = t0 + i * dt
            z_f = (depth_d - 1.0) * D - rate * (t - (t0 if start is None else start))
            h = pos[:, 2] - D          # height above the base top
            u = np.where(h > z_f, shear * (h - z_f), 0.0) if profile is None else profile(h, t)
            u[types == 2] = 0.0
            vel = np.zeros_like(pos)
            vel[:, 1] = u + noise * rng.standard_normal(len(pos)) * (types == 1)
            w.append(t, i, pos, vel)
    return ParticleFrames.open(path)


def test_the_front_of_a_known_layer_descends_at_its_speed_at_every_threshold(tmp_path):
    rate = 0.02    # m/s: 16 d of bed in 0.6 s
    p = velocity_profiles(_layer(tmp_path / "particles.h5", rate))
    out = front_speeds(p)
    for th, r in out["by_threshold"].items():
        assert r["usable"], r
        # the interface sits a constant height above z_f at each threshold (a linear profile),
        # so its speed is the front's; slicing costs at most a slice over the window
        assert r["rate"] == pytest.approx(rate, rel=0.02), th
        assert r["interval95"][0] <= rate <= r["interval95"][1] or abs(r["rate"] - rate) < 1e-4 * rate, th
    # the interface lies thr / shear above the front: 1, 2 and 4 d at 0.5, 1 and 2 % of sqrt(gd)
    z_s, surface = interface_heights(p, 0.01 * math.sqrt(G * D))
    z_f = (20.0 - 1.0) * D - rate * p.times
    inside = (z_s > 2 * D) & (z_s < surface - 2 * D)
    assert np.allclose(z_s[inside] - z_f[inside], 2 * D, atol=0.3 * D)
    assert np.allclose(surface, 20.0 * D, atol=0.5 * D)


def test_velocity_noise_leaves_the_front_speed_within_its_interval(tmp_path):
    # 2e-4 m/s per grain (a quarter of the threshold): a slice's mean of 200 grains is 1.4e-5 m/s off
    rate = 0.01
    p = velocity_profiles(_layer(tmp_path / "particles.h5", rate, noise=2e-4, seed=3))
    r = front_speeds(p)["by_threshold"]["0.01"]
    assert r["usable"]
    assert r["rate"] == pytest.approx(rate, rel=0.05)


def test_a_layer_that_never_starts_and_one_too_fast_for_the_frames_say_so(tmp_path):
    still = velocity_profiles(_layer(tmp_path / "still.h5", 0.0, shear=0.0))
    r = front_speeds(still)["by_threshold"]["0.01"]
    assert not r["usable"] and "never left the surface" in r["reason"]
    fast = velocity_profiles(_layer(tmp_path / "fast.h5", 2.0, frames=5))   # 20 d in 0.01 s
    r = front_speeds(fast)["by_threshold"]["0.01"]
    assert not r["usable"] and "faster than the frames" in r["reason"]


def test_a_layer_moving_over_its_whole_depth_at_the_first_frame_gives_a_lower_bound(tmp_path):
    # the front reaches the base between the tilt's start (t = 0.18 s) and the first frame (0.19 s):
    # only "faster than 19 d - 2 d margin in 0.01 s" can be said, 1.275 m/s
    p = velocity_profiles(_layer(tmp_path / "particles.h5", 10.0, frames=20, t0=0.19, start=0.18))
    out = front_speeds(p, onset=0.18)
    r = out["by_threshold"]["0.01"]
    assert not r["usable"] and r["crossed_by"] == pytest.approx(0.19)
    assert "before the frames began" in r["reason"]
    assert r["lower_bound"] == pytest.approx((20.0 - 2.0) * D / 0.01, rel=0.03)
    # the grains 1-3 d above the base move (the synthetic layer's shear) at every frame
    assert out["near_base_speed_sqrt_gd"]["first"] > 0.1


# -- the arrest of a decelerating layer ------------------------------------------------------------

def _grain_heights(depth_d):
    """The heights above the base top of _layer's grains (one lattice layer per half diameter)."""
    return (np.arange(int(round(depth_d / 0.5))) + 0.5) * 0.5 * D


def test_a_layer_slowing_in_the_shape_of_its_profile_has_no_front_of_its_own(tmp_path):
    # u = a (t_a - t) h / H: a constant deceleration of a linear profile. The interface at u_th sits
    # at z_s = H u_th / (a (t_a - t)), the same curve in time rescaled by u_th, so its rise scales
    # as 1 / u_th (exponent -1), while the height where u is 10 % of the surface's stays at 0.1 H.
    depth_d, a, t_a = 12.0, 0.2, 0.45
    h_grains = _grain_heights(depth_d)
    top = h_grains.max()

    def profile(h, t):
        return a * max(t_a - t, 0.0) * np.clip(h, 0.0, None) / top

    p = velocity_profiles(_layer(tmp_path / "particles.h5", 0.0, depth_d=depth_d, frames=200, dt=0.0025,
                                 profile=profile))
    # (thresholds whose crossings lie where the layer still flows: its mean above 1 % of sqrt(g d))
    out = arrest(p, thresholds=(0.02, 0.04, 0.08))
    k = out["threshold_exponent"]
    assert k is not None and k["value"] == pytest.approx(-1.0, abs=0.1), k
    rel = out["relative_interface"]
    assert rel["usable"]
    assert abs(rel["rise"]) < 0.02 * out["by_threshold"]["0.04"]["rise"]
    assert out["relative_interface"]["spread"] < 0.02 * out["by_threshold"]["0.04"]["rise"]
    assert rel["from_height_d"] == pytest.approx(0.1 * top / D, abs=0.3)
    # the layer's deceleration is a times the mean of h / H over the grains (computed here from the lattice)
    dec = out["deceleration"]
    assert dec["value"] == pytest.approx(a * np.mean(h_grains / top), rel=1e-6)
    # each band is at rest once a (t_a - t) times its mean h / H is below 1 % of sqrt(g d): the
    # surface's top two slices 20 ms before t_a, the base band (1-3 d) 0.2 s before (next frame)
    still = 0.01 * math.sqrt(G * D)
    f_surface = np.mean(h_grains[-2:]) / top
    band = h_grains[(h_grains >= 1 * D) & (h_grains <= 3 * D)]
    f_band = np.mean(band) / top
    for key, f in (("surface_at_rest_after", f_surface), ("base_band_at_rest_after", f_band)):
        assert t_a - still / (a * f) <= out[key] < t_a - still / (a * f) + 0.005, key


def test_a_layer_stopping_from_the_base_up_at_a_rate_has_that_rate_at_every_threshold(tmp_path):
    # a bed rising at w under a plug at U above a shear band of 2 d: the rise is w at every
    # threshold (exponent 0), and the relative interface rises with it
    depth_d, w, speed, band = 12.0, 0.015, 0.05, 2 * D

    def profile(h, t):
        z_f = w * t
        return speed * np.clip((h - z_f) / band, 0.0, 1.0)

    p = velocity_profiles(_layer(tmp_path / "particles.h5", 0.0, depth_d=depth_d, frames=100, dt=0.005,
                                 profile=profile))
    out = arrest(p)
    for th, r in out["by_threshold"].items():
        assert r["usable"], (th, r)
        assert r["rise"] == pytest.approx(w, rel=0.03), th
    k = out["threshold_exponent"]
    assert abs(k["value"]) < 0.03, k
    rel = out["relative_interface"]
    assert rel["usable"] and rel["rise"] == pytest.approx(w, rel=0.03)
    # the plug keeps its speed: the surface moves at U until the bed reaches it
    assert out["series"]["surface_velocity"][10] == pytest.approx(speed, rel=1e-9)
