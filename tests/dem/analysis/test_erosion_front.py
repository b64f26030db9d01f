"""The erosion front of a tilted deep layer, on particle files whose front is known by construction."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem.analysis.erosion_front import front_speeds, interface_heights, velocity_profiles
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
