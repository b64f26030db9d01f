"""Synthetic particle systems with known answers, for the DEM analysis tests.

``make_lattice_system`` puts spheres of diameter d on a simple cubic lattice
of spacing d (packing pi/6) in a channel of ``n_x`` lattice columns across
the width (side walls at x = 0 and x = n_x d), ``n_y`` sites along the flow
(periodic length n_y d) and ``heights[i]`` layers in column i; layer k has
its centres at z = (k + 1/2) d. Velocities come from ``velocity(x, z)``.
With bins of one diameter aligned with the lattice, every sphere lies inside
one bin, so the binned fields are known in closed form.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from dem.particles.writer import ParticleWriter

D = 1.0e-3  # m
RHO = 1000.0  # kg/m^3


@dataclass
class LatticeSystem:
    position: np.ndarray  # (N, 3)
    velocity: np.ndarray  # (N, 3) mean velocity of each particle
    radius: np.ndarray
    types: np.ndarray
    scene: dict
    d: float


def make_lattice_system(seed=0, *, n_x=8, n_y=6, heights=None, velocity=None, keep=None, d=D, slope=20.0,
                        x_offset=0.0):
    """Spheres on a simple cubic lattice; ``keep[k]`` is the fraction of sites kept in layer k."""
    rng = np.random.default_rng(seed)
    heights = np.full(n_x, 6) if heights is None else np.asarray(heights)
    pos = []
    for i in range(n_x):
        for k in range(int(heights[i])):
            sites = [(i, j, k) for j in range(n_y)]
            if keep is not None:
                n_keep = int(round(keep[k] * n_y))
                sites = [sites[j] for j in sorted(rng.choice(n_y, n_keep, replace=False))]
            pos.extend(sites)
    pos = (np.asarray(pos, dtype=float) + 0.5) * d
    pos[:, 0] += x_offset
    if velocity is None:
        vel = np.zeros_like(pos)
    else:
        vel = np.array([velocity(p[0], p[2]) for p in pos], dtype=float).reshape(-1, 3)
    n = len(pos)
    scene = {
        "name": "lattice",
        "particles": {"diameter": d, "diameter_spread": 0.0, "density": RHO, "restitution": 0.9},
        "walls": {"side_walls": True},
        "channel": {"width": n_x + 2 * x_offset / d, "length": n_y, "fill_height": int(max(heights)),
                    "slope": slope, "base": "flat", "weir_height": 0},
        "run": {"seed": seed},
    }
    return LatticeSystem(pos, vel, np.full(n, d / 2), np.ones(n, dtype=np.int32), scene, d)


def write_particles(path, system: LatticeSystem, n_frames=10, *, noise=0.0, seed=0, dt=1e-3, shift_y=True,
                    stress=None):
    """Write frames of ``system``: each frame shifts the lattice along y by a random amount
    (periodic: the binned fields do not change) and adds Gaussian velocity noise."""
    rng = np.random.default_rng(seed)
    L = system.scene["channel"]["length"] * system.d
    with ParticleWriter(path, ids=np.arange(1, len(system.radius) + 1), radius=system.radius, types=system.types,
                        scene_json=json.dumps(system.scene), lammps_version="synthetic",
                        with_stress=stress is not None) as w:
        for t in range(n_frames):
            pos = system.position.copy()
            if shift_y:
                pos[:, 1] = (pos[:, 1] + rng.uniform(0, L)) % L
            vel = system.velocity + noise * rng.standard_normal(system.velocity.shape)
            w.append(t * dt, t * 100, pos, vel, None if stress is None else stress(pos))
    return path


@pytest.fixture
def synth():
    """The helpers of this file, as a fixture (tests/dem is not a package)."""
    return SimpleNamespace(make=make_lattice_system, write=write_particles, D=D, RHO=RHO)
