"""Momentum balance of the free grains during sampling (pure numpy, no LAMMPS).

In a flow that is steady and uniform along the periodic length, the downslope
weight of the free grains equals the shear the base and the side walls (and a
weir) exert on them. Every sampled frame records the total force on the free
grains from each boundary:

- base: minus the force on the frozen base grains (type 2; their mutual
  contacts are excluded from the neighbour list, so what acts on them comes
  from free grains only), plus the base-plane wall fix (grains slipping
  between base grains);
- side walls and weir: the sum of their wall fixes' per-grain contact forces.

Newton's second law for the free grains, along the slope y, is
M dV/dt = W sin(theta) + F_base,y + F_wall,y + F_weir,y; the residual
(W sin(theta) + sum F_y) / (W sin(theta)) is therefore the mean acceleration
over g sin(theta): zero within its error in a steady flow (on a level channel,
theta = 0, it is a share of the normal weight: ``residual_of``). Means and their
standard errors come from consecutive blocks of frames (Student t would widen
nothing here: the errors are reported, the 3-sigma verdict uses them as they
are). Effective friction coefficients: wall shear over wall normal force
(the sum of |f_x| of the side-wall contacts) and base shear over base normal
force.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

RESIDUAL_SIGMAS = 3.0  # a residual further from zero than this many standard errors: not steady


@dataclass
class ForceRecorder:
    """Per-frame boundary forces on the free grains (N)."""

    weight: np.ndarray                    # (3,) total weight of the free grains, N
    times: list = field(default_factory=list)
    base: list = field(default_factory=list)        # (3,) per frame
    walls: list = field(default_factory=list)       # (3,)
    weir: list = field(default_factory=list)        # (3,)
    wall_normal: list = field(default_factory=list)  # sum |f_x| of side-wall contacts
    momentum: list = field(default_factory=list)     # downslope momentum of the free grains, kg m/s

    def add(self, time: float, forces, types, fixes: dict[str, np.ndarray], momentum_y: float) -> None:
        """One frame: ``forces`` (N, 3) per-atom forces, ``types`` (N,), ``fixes`` wall-fix id ->
        contacts (N, 8) [touching, fx, fy, fz, ...]."""
        base = -np.sum(np.asarray(forces)[np.asarray(types) == 2], axis=0)
        zero = np.zeros(3)

        def fix_force(name):
            c = fixes.get(name)
            if c is None:
                return zero, 0.0
            touching = c[:, 0] > 0
            f = c[touching, 1:4]
            return f.sum(axis=0), float(np.sum(np.abs(f[:, 0])))

        base = base + fix_force("basewall")[0]
        walls, normal = fix_force("sidewalls")
        self.times.append(float(time))
        self.base.append(np.asarray(base, dtype=float))
        self.walls.append(np.asarray(walls, dtype=float))
        self.weir.append(np.asarray(fix_force("weir")[0], dtype=float))
        self.wall_normal.append(normal)
        self.momentum.append(float(momentum_y))

    def summary(self, n_blocks: int = 10) -> dict:
        """The balance with block standard errors (see the module docstring)."""
        return balance(np.asarray(self.times), self.weight, np.asarray(self.base), np.asarray(self.walls),
                       np.asarray(self.weir), np.asarray(self.wall_normal), np.asarray(self.momentum), n_blocks)


def _blocks(values: np.ndarray, nb: int) -> np.ndarray:
    return np.array([part.mean(axis=0) for part in np.array_split(values, nb)])


def _mean_err(block_values: np.ndarray) -> tuple[float, float]:
    v = np.asarray(block_values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))


def balance(times, weight, base, walls, weir, wall_normal, momentum, n_blocks: int = 10) -> dict:
    """Weight component, boundary shears, residual and effective frictions with standard errors."""
    n = len(times)
    if n < 4:
        return {"frames": n, "note": "fewer than 4 frames: no force balance"}
    nb = max(2, min(n_blocks, n // 2))
    wy = float(weight[1])
    b, w, r = _blocks(base, nb), _blocks(walls, nb), _blocks(weir, nb)
    wn = _blocks(wall_normal, nb)
    # the residual is a share of the downslope weight; on a level channel (none) of the normal one
    scale, scale_name = (wy, "weight_downslope") if wy != 0.0 else (float(-weight[2]), "weight_normal")
    resid = (wy + b[:, 1] + w[:, 1] + r[:, 1]) / scale
    out = {"frames": n, "blocks": nb, "units": "N; residual, frictions dimensionless",
           "weight_downslope": wy, "weight_normal": float(-weight[2]), "residual_of": scale_name}
    for name, vals in (("base_shear", -b[:, 1]), ("base_normal", b[:, 2]), ("wall_shear", -w[:, 1]),
                       ("wall_normal", wn), ("weir_shear", -r[:, 1]), ("residual", resid)):
        m, e = _mean_err(vals)
        out[name] = {"value": m, "stderr": e}
    with np.errstate(divide="ignore", invalid="ignore"):
        for name, num, den in (("wall_friction", -w[:, 1], wn), ("base_friction", -b[:, 1], b[:, 2])):
            if np.all(den > 0):
                m, e = _mean_err(num / den)
                out[name] = {"value": m, "stderr": e}
            else:
                out[name] = {"value": None, "stderr": None}
    # The same residual from the change of the free grains' momentum: M dV/dt / (W sin theta).
    t = np.asarray(times, dtype=float)
    if t[-1] > t[0]:
        slope = np.polyfit(t - t.mean(), np.asarray(momentum, dtype=float), 1)[0]
        out["residual_from_momentum"] = float(slope / scale)
    res = out["residual"]
    out["balanced"] = bool(abs(res["value"]) <= RESIDUAL_SIGMAS * res["stderr"])
    return out
