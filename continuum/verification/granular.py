"""Verification of the granular model: stress matrix, self-convergence, error against run time.

    stress = stress_matrix()                 # DataFrame: every extreme state, stable or refused
    conv = self_convergence(quick=True)      # L1 against a fine run, every solver and order

The report section is written by ``write_granular_section`` (appended to the
`granflow continuum verify` report by ``continuum.verification.report`` callers, or on
its own).
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.errors import CaseError, NumericalFailure
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve

SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]


# --- stress matrix ---------------------------------------------------------------

def stress_case(d_over_h: float, froude: float, slope: float, phi: float, solver="hllem", order=1,
                cells=20, steps=50) -> Case:
    d = 7.5e-4
    h = d / d_over_h if d_over_h > 0 else 0.0
    u = froude * math.sqrt(9.81 * h) if h > 0 else 0.0
    dx = 0.2 / cells
    t_end = steps * dx / max(abs(u) + 4.0 * math.sqrt(9.81 * max(h, d)), 1e-3)
    return Case.from_dict({
        "model": "granular", "name": "stress",
        "grid": {"x_min": 0.0, "x_max": 0.2, "cells": cells},
        "initial": {"kind": "uniform", "h": h, "U": u, "slope_angle": slope},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": "wall", "right": "wall"},
        "run": {"t_end": t_end, "snapshots": 1, "max_steps": 100 * steps},   # a 100-fold time-step collapse stops it
        "closure": {"phi": phi},
        # the erodible bed ends at its lowest point: a horizontal rigid base there
        "parameters": {"rigid_base": -math.sin(math.radians(slope)) * (0.2 - dx)},
    })


def stress_matrix(d_over_h=(1e-4, 1e-3, 0.01, 0.1), froude=(0.0, 0.5, 2.0, 10.0), slopes=(0.0, 20.0, 45.0),
                  phis=(10.0, 40.0), extra=True, solvers=tuple(SOLVERS), orders=(1, 2)) -> pd.DataFrame:
    combos = list(itertools.product(d_over_h, froude, slopes, phis))
    if extra:
        combos += [(7.5e-4 / 1e-9, 1.0, 20.0, 20.0),   # h = 1e-9 m, moving: below the resting layer
                   (7.5e-4 / 1e-9, 0.0, 20.0, 20.0)]   # h = 1e-9 m at rest: a resting layer
    rows = []
    for (r, fr, slope, phi), solver, order in itertools.product(combos, solvers, orders):
        row = {"d_over_h": r, "h_m": 7.5e-4 / r, "Fr": fr, "slope_deg": slope, "phi_deg": phi,
               "solver": solver, "order": order}
        try:
            case = stress_case(r, fr, slope, phi, solver, order)
        except CaseError as exc:
            rows.append({**row, "outcome": "refused", "reason": str(exc)})
            continue
        try:
            sol = solve(case)
        except NumericalFailure as exc:
            rows.append({**row, "outcome": "failed", "reason": str(exc)[:120]})
            continue
        f = sol.fields
        ok = all(np.isfinite(f[k]).all() for k in f) and (f["h"] >= 0).all() and \
            (f["C"] >= 0).all() and (f["C"] <= case.closure.c_star + 1e-15).all()
        rows.append({**row, "outcome": "stable" if ok else "out of bounds",
                     "steps": sol.steps, "dt_mean_s": case.t_end / max(sol.steps, 1),
                     "solid_mass_error": sol.conservation_error["Q1"],
                     "removed_volume_m3": sol.removed_volume, "reason": ""})
    return pd.DataFrame(rows)


# --- self-convergence and error against run time --------------------------------------

def dam_break_case(cells: int, solver: str, order: int, t_end: float = 0.1) -> Case:
    """The thesis dam break (cases/granular_dam_break.toml) on [-0.5, 0.5] m at t = 0.1 s, mid-collapse."""
    return Case.from_dict({
        "model": "granular", "name": "dam break (convergence)",
        "grid": {"x_min": -0.5, "x_max": 0.5, "cells": cells},
        "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": "wall", "right": "wall"},
        "run": {"t_end": t_end, "snapshots": 1, "max_steps": 2_000_000},
        "parameters": {"rigid_base": 0.0}, "closure": {"alpha_cu": 1.0}})


def uniform_case(cells: int, solver: str, order: int, t_end: float = 0.15) -> Case:
    """The thesis's uniform flow on the friction slope fed with a periodic discharge (7.4.2)."""
    return Case.from_dict({
        "model": "granular", "name": "perturbed uniform flow (convergence)",
        "grid": {"x_min": 0.0, "x_max": 2.0, "cells": cells},
        "initial": {"kind": "uniform", "h": 0.05, "U": 0.5, "z_b0": 0.0, "x_ref": 0.0},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": {"kind": "uniform", "discharge": {"amplitude": 2e-3, "period": 0.1}},
                     "right": {"kind": "uniform"}},
        "run": {"t_end": t_end, "snapshots": 1, "max_steps": 2_000_000}})


def _coarsen(fine: np.ndarray, factor: int) -> np.ndarray:
    return fine.reshape(-1, factor).mean(axis=1)


def self_convergence(problems=("dam break", "perturbed uniform flow"), cells=(100, 200, 400, 800, 1600),
                     reference_cells=3200, schemes=SCHEMES, reference=("hllem", 2), progress=None) -> pd.DataFrame:
    """L1 error of eta against a fine run (coarsened by averaging), and the wall time."""
    makers = {"dam break": dam_break_case, "perturbed uniform flow": uniform_case}
    rows = []
    for name in problems:
        make = makers[name]
        ref = solve(make(reference_cells, *reference))
        length = ref.x[-1] - ref.x[0] + (ref.x[1] - ref.x[0])
        for n in cells:
            eta_ref = _coarsen(ref.final("eta"), reference_cells // n)
            for solver, order in schemes:
                if progress:
                    progress(f"verify granular: {name}, {n} cells, {solver} order {order}")
                row = {"problem": name, "solver": solver, "order": order, "cells": n}
                try:
                    sol = solve(make(n, solver, order))
                except NumericalFailure as exc:
                    rows.append({**row, "L1_eta": np.nan, "wall_time_s": np.nan, "note": str(exc)[:80]})
                    continue
                err = float(np.abs(sol.final("eta") - eta_ref).sum() * length / n)
                rows.append({**row, "L1_eta": err, "wall_time_s": sol.wall_time, "steps": sol.steps,
                             "solid_mass_error": sol.conservation_error["Q1"], "note": ""})
    return pd.DataFrame(rows)


SCALE = {"dam break": 0.2 * 1.0, "perturbed uniform flow": 0.05 * 2.0}   # m^2: step x domain, h x length


def cheapest(conv: pd.DataFrame, scale: dict = SCALE, targets=(1e-2, 1e-3)) -> pd.DataFrame:
    """For a relative L1 target (error / scale[problem]), the scheme reaching it in the least time."""
    rows = []
    for (problem, grp) in conv.groupby("problem"):
        rel = grp.L1_eta / scale[problem]
        for target in targets:
            ok = grp[rel <= target]
            if ok.empty:
                rows.append({"problem": problem, "relative_L1_target": target, "scheme": "none reached it"})
                continue
            best = ok.loc[ok.wall_time_s.idxmin()]
            rows.append({"problem": problem, "relative_L1_target": target,
                         "scheme": f"{best.solver} order {int(best.order)}", "cells": int(best.cells),
                         "wall_time_s": float(best.wall_time_s)})
    return pd.DataFrame(rows)
