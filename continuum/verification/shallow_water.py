"""Verification of the finite volume core on shallow water, where exact answers exist.

    results = run_verification(quick=False)
    write_report(results, "verify-out")   # report.md, *.csv, *.png

Parts:
- exact Riemann problems (wet shocks and rarefactions, dry right / left /
  middle): L1 error of every solver and order against the exact solution;
- LeVeque (1998) perturbation over a bump (epsilon = 0.2, 1e-3) against a
  fine-grid reference, and the lake at rest (epsilon = 0) in float32 and
  float64 (the C-property);
- observed convergence order on a smooth simple wave (exact by characteristics);
- error against run time for every scheme.
Wet/dry fronts and bed steps (against SWASHES and exact solutions) are in ``wet_dry``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.verification.exact import ExactRiemann
from continuum.cases.initial import simple_wave_initial
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve

G = 9.81
SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]


@dataclass(frozen=True)
class RiemannProblem:
    name: str
    h_l: float
    u_l: float
    h_r: float
    u_r: float
    x_min: float
    x_max: float
    t_end: float

    @property
    def exact(self) -> ExactRiemann:
        return ExactRiemann(self.h_l, self.u_l, self.h_r, self.u_r, g=G, x0=0.0)


RIEMANN_PROBLEMS = [
    RiemannProblem("wet dam break (rarefaction + shock)", 1.0, 0.0, 0.1, 0.0, -5.0, 5.0, 0.5),
    RiemannProblem("two shocks", 1.0, 2.0, 1.0, -2.0, -5.0, 5.0, 0.5),
    RiemannProblem("two rarefactions", 1.0, -1.0, 1.0, 1.0, -5.0, 5.0, 0.5),
    RiemannProblem("dry right (dam break on a dry bed)", 1.0, 0.0, 0.0, 0.0, -5.0, 5.0, 0.5),
    RiemannProblem("dry left", 0.0, 0.0, 1.0, 0.0, -5.0, 5.0, 0.5),
    RiemannProblem("dry middle (rarefactions pull apart)", 1.0, -7.0, 1.0, 7.0, -10.0, 10.0, 0.5),
]


def riemann_case(rp: RiemannProblem, cells: int, solver: str, order: int, cfl: float = 0.9) -> Case:
    return Case.from_dict({
        "model": "shallow_water", "name": rp.name,
        "grid": {"x_min": rp.x_min, "x_max": rp.x_max, "cells": cells},
        "initial": {"kind": "riemann", "x0": 0.0, "left": {"h": rp.h_l, "u": rp.u_l},
                    "right": {"h": rp.h_r, "u": rp.u_r}},
        "numerics": {"solver": solver, "order": order, "cfl": cfl},
        "run": {"t_end": rp.t_end, "snapshots": 1},
        "parameters": {"g": G},
    })


def riemann_errors(cells_list, problems=RIEMANN_PROBLEMS, schemes=SCHEMES) -> pd.DataFrame:
    rows = []
    for solver, order in schemes:  # load the compiled kernels before anything is timed
        solve(riemann_case(problems[0], 16, solver, order))
    for rp in problems:
        exact = rp.exact
        for cells in cells_list:
            edges = np.linspace(rp.x_min, rp.x_max, cells + 1)
            h_ex, hu_ex = exact.cell_averages(edges, rp.t_end)
            dx = edges[1] - edges[0]
            for solver, order in schemes:
                sol = solve(riemann_case(rp, cells, solver, order))
                h = sol.final("h")
                hu = h * sol.final("u")
                rows.append({
                    "problem": rp.name, "solver": solver, "order": order, "cells": cells,
                    "L1_h": float(np.abs(h - h_ex).sum() * dx),
                    "L1_hu": float(np.abs(hu - hu_ex).sum() * dx),
                    "wall_time_s": sol.wall_time, "steps": sol.steps,
                    "mass_error": sol.conservation_error["h"],
                })
    return pd.DataFrame(rows)


def leveque_case(epsilon: float, cells: int, solver: str, order: int, precision="float64",
                 t_end: float = 0.2) -> Case:
    return Case.from_dict({
        "model": "shallow_water", "name": f"leveque eps={epsilon}",
        "grid": {"x_min": 0.0, "x_max": 2.0, "cells": cells},
        "initial": {"kind": "leveque", "epsilon": epsilon},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9, "precision": precision},
        "run": {"t_end": t_end, "snapshots": 1},
        "parameters": {"g": G},
    })


def _coarsen(fine: np.ndarray, factor: int) -> np.ndarray:
    return fine.reshape(-1, factor).mean(axis=1)


def leveque_errors(cells: int = 400, reference_cells: int = 6400, schemes=SCHEMES) -> pd.DataFrame:
    rows = []
    for eps in (0.2, 1e-3):
        ref = solve(leveque_case(eps, reference_cells, "osher", 2))
        eta_ref = _coarsen(ref.final("eta"), reference_cells // cells)
        for solver, order in schemes:
            sol = solve(leveque_case(eps, cells, solver, order))
            err = np.abs(sol.final("eta") - eta_ref).sum() * (2.0 / cells)
            rows.append({"epsilon": eps, "solver": solver, "order": order, "cells": cells,
                         "reference_cells": reference_cells,
                         "L1_eta": float(err), "L1_eta_relative_to_eps": float(err / (0.1 * eps)),
                         "wall_time_s": sol.wall_time})
    return pd.DataFrame(rows)


def lake_at_rest(cells: int = 400, schemes=SCHEMES, t_end: float = 0.2) -> pd.DataFrame:
    rows = []
    for precision in ("float32", "float64"):
        for solver, order in schemes:
            sol = solve(leveque_case(0.0, cells, solver, order, precision=precision, t_end=t_end))
            u = sol.fields["u"]
            eta = sol.fields["eta"]
            rows.append({"precision": precision, "solver": solver, "order": order, "cells": cells,
                         "Linf_u": float(np.abs(u).max()), "Linf_eta_minus_1": float(np.abs(eta - 1.0).max()),
                         "steps": sol.steps})
    return pd.DataFrame(rows)


def simple_wave_exact(x: np.ndarray, t: float, h0: float, amplitude: float, length: float = 1.0):
    """Exact simple wave by characteristics: u + c is constant on x = xi + (u + c)(xi) t."""
    c_ref = math.sqrt(G * h0)

    def speed(xi):
        h, u = simple_wave_initial(xi, h0, amplitude, length, G)
        return u + np.sqrt(G * h)

    xi = x - speed(x) * t
    for _ in range(100):
        dxi = 1e-7
        res = xi + speed(xi) * t - x
        dres = 1.0 + (speed(xi + dxi) - speed(xi - dxi)) / (2 * dxi) * t
        step = res / dres
        xi = xi - step
        if np.max(np.abs(step)) < 1e-15:
            break
    lam = speed(xi)
    c = (lam + 2.0 * c_ref) / 3.0
    return c * c / G, 2.0 * (c - c_ref)


def smooth_convergence(cells_list=(50, 100, 200, 400, 800), schemes=SCHEMES, limiter="vanleer",
                       h0=1.0, amplitude=0.05, t_end=0.15) -> pd.DataFrame:
    rows = []
    nodes, weights = np.polynomial.legendre.leggauss(6)
    for cells in cells_list:
        edges = np.linspace(0.0, 1.0, cells + 1)
        a, b = edges[:-1, None], edges[1:, None]
        xs = 0.5 * (a + b) + 0.5 * (b - a) * nodes[None, :]
        h_pts, _ = simple_wave_exact(xs.ravel(), t_end, h0, amplitude)
        h_ex = 0.5 * (h_pts.reshape(xs.shape) * weights).sum(axis=1)
        for solver, order in schemes:
            case = Case.from_dict({
                "model": "shallow_water", "name": "simple wave",
                "grid": {"x_min": 0.0, "x_max": 1.0, "cells": cells},
                "initial": {"kind": "simple_wave", "h0": h0, "amplitude": amplitude, "length": 1.0},
                "numerics": {"solver": solver, "order": order, "cfl": 0.9, "limiter": limiter},
                "boundary": {"left": "periodic", "right": "periodic"},
                "run": {"t_end": t_end, "snapshots": 1}, "parameters": {"g": G},
            })
            sol = solve(case)
            rows.append({"solver": solver, "order": order, "cells": cells,
                         "L1_h": float(np.abs(sol.final("h") - h_ex).sum() / cells),
                         "wall_time_s": sol.wall_time})
    df = pd.DataFrame(rows)
    df["observed_order"] = np.nan
    for (solver, order), grp in df.groupby(["solver", "order"]):
        grp = grp.sort_values("cells")
        e = grp["L1_h"].to_numpy()
        n = grp["cells"].to_numpy()
        obs = np.concatenate([[np.nan], np.log(e[:-1] / e[1:]) / np.log(n[1:] / n[:-1])])
        df.loc[grp.index, "observed_order"] = obs
    return df
