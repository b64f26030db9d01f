"""Channel geometry a case gives as functions of x: piecewise-linear tables.

    [geometry]
    width = [[0.0, 2.0], [10.0, 1.0]]                       # (x, B) pairs: a linear contraction
    rigid_base = [[-1.5, 0.0], [0.0, 0.0], [0.0, 0.3], [1.5, 0.3]]   # a 0.3 m step at x = 0

A field is a number (constant) or a list of [x, value] pairs with non-decreasing x covering the
grid [x_min, x_max], linear between points. A step is two points at the same x: the first value
holds up to that x, the second from there on (a third point at the same x is refused). The
kernels receive each cell's mean of the function over the cell (exact for a piecewise-linear
function), so a step on a cell face stays a step, and the ghost cells repeat the first and last
cells (mirror them at walls, wrap at periodic ends).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from continuum.errors import CaseError


@dataclass(frozen=True)
class Profile:
    """A piecewise-linear function of x (steps allowed), from a case's table."""

    x: tuple[float, ...]
    value: tuple[float, ...]

    @classmethod
    def parse(cls, spec: Any, path: str, x_min: float, x_max: float, *, positive: bool = False) -> "Profile":
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            pts = [[x_min, spec], [x_max, spec]]
        elif isinstance(spec, (list, tuple)) and len(spec) >= 2:
            pts = spec
        else:
            raise CaseError(f"{path} = {spec!r} must be a number or a list of at least two [x, value] pairs")
        xs, vs = [], []
        for k, pt in enumerate(pts):
            ok = isinstance(pt, (list, tuple)) and len(pt) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pt)
            if not ok:
                raise CaseError(f"{path}[{k}] = {pt!r} must be a pair [x, value] of finite numbers")
            xs.append(float(pt[0]))
            vs.append(float(pt[1]))
        for k in range(1, len(xs)):
            if xs[k] < xs[k - 1]:
                raise CaseError(f"{path}[{k}]: x = {xs[k]!r} m is below the previous point's {xs[k - 1]!r} m; "
                                "allowed: non-decreasing x")
            if k >= 2 and xs[k] == xs[k - 1] == xs[k - 2]:
                raise CaseError(f"{path}[{k}]: three points at x = {xs[k]!r} m; allowed: at most two (a step)")
        if xs[0] > x_min or xs[-1] < x_max:
            raise CaseError(f"{path} covers [{xs[0]!r}, {xs[-1]!r}] m, not the grid [{x_min!r}, {x_max!r}] m; "
                            "allowed: a table whose x range contains the grid")
        if positive and min(vs) <= 0.0:
            raise CaseError(f"{path}: value {min(vs)!r} m must be positive")
        return cls(tuple(xs), tuple(vs))

    def at(self, x: np.ndarray) -> np.ndarray:
        """Point values (at a step: the value on its right)."""
        x = np.asarray(x, dtype=np.float64)
        xs = np.asarray(self.x)
        vs = np.asarray(self.value)
        k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2)
        x0, x1, v0, v1 = xs[k], xs[k + 1], vs[k], vs[k + 1]
        span = np.where(x1 > x0, x1 - x0, 1.0)
        out = np.where(x1 > x0, v0 + (v1 - v0) * (x - x0) / span, v1)
        return np.where(x <= xs[0], vs[0], np.where(x >= xs[-1], vs[-1], out))

    def integral(self, x: np.ndarray) -> np.ndarray:
        """int_{x_0}^{x} f, exact for the piecewise-linear f (steps have no width)."""
        x = np.asarray(x, dtype=np.float64)
        xs = np.asarray(self.x)
        vs = np.asarray(self.value)
        seg = 0.5 * (vs[1:] + vs[:-1]) * np.diff(xs)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2)
        x0 = xs[k]
        return cum[k] + 0.5 * (vs[k] + self.at(x)) * (x - x0)

    def cell_means(self, faces: np.ndarray) -> np.ndarray:
        """Means over the cells between successive faces."""
        f = self.integral(faces)
        return np.diff(f) / np.diff(faces)


def cell_geometry(profiles: list[Profile | None], defaults: list[float], x_min: float, dx: float, cells: int,
                  ng: int, left: str, right: str) -> np.ndarray:
    """(cells + 2 ng, 2) array of cell means, ghosts included (see the module docstring)."""
    out = np.empty((cells + 2 * ng, 2))
    faces = x_min + dx * np.arange(cells + 1)
    for k in range(2):
        prof = profiles[k] if k < len(profiles) else None
        inner = np.full(cells, defaults[k] if k < len(defaults) else 0.0) if prof is None else prof.cell_means(faces)
        col = out[:, k]
        col[ng:ng + cells] = inner
        for g in range(ng):
            il, ir = ng - 1 - g, ng + cells + g
            col[il] = inner[cells - 1 - g] if left == "periodic" else inner[g] if left == "wall" else inner[0]
            col[ir] = inner[g] if right == "periodic" else inner[cells - 1 - g] if right == "wall" else inner[-1]
    return out
