"""Wet/dry fronts over topography, against exact and independent answers.

    lake_at_rest_wet_dry()        # a lake against a dry step and around an emerged bump: round-off
    thacker_errors((200, 400, 800))   # moving shoreline in a parabolic bowl, vs SWASHES
    dry_bed_step_errors((200, 400, 800))  # dam break onto a dry bed over a step, vs the exact solution
    swashes_errors((200, 400, 800))   # Ritter, Stoker, dam break over a wet step, vs SWASHES

Every error is an L1 norm over the domain, sum |h - h_ref| dx in m^2 (h_ref at the cell
centres), with the observed order log2(e_N / e_2N) between successive resolutions.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.verification.exact import DryBedStepRiemann
from continuum.verification.swashes_oracle import (
    BED_STEP,
    EMERGED_BUMP,
    RITTER,
    STOKER,
    THACKER,
    swashes_solution,
)

G = 9.81
SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]
STEP_LAKE = {"left": {"h": 0.3, "u": 0.0, "b": 0.0}, "right": {"h": 0.0, "u": 0.0, "b": 0.5}}


def _case(name, grid, initial, solver, order, t_end, precision="float64", boundary=("wall", "wall")) -> Case:
    return Case.from_dict({
        "model": "shallow_water", "name": name, "grid": grid, "initial": initial,
        "numerics": {"solver": solver, "order": order, "cfl": 0.9, "precision": precision},
        "boundary": {"left": boundary[0], "right": boundary[1]},
        "run": {"t_end": t_end, "snapshots": 1}, "parameters": {"g": G},
    })


def step_lake_case(cells, solver, order, precision="float64", t_end=2.0) -> Case:
    """0.3 m of still water on b = 0 against a 0.5 m bed step, dry on top."""
    return _case("lake at rest against a dry step", {"x_min": -1.0, "x_max": 1.0, "cells": cells},
                 {"kind": "riemann", "x0": 0.0, **STEP_LAKE}, solver, order, t_end, precision)


def bump_lake_case(cells, solver, order, precision="float64", t_end=2.0) -> Case:
    """SWASHES's lake at rest (eta = 0.1 m) around the 0.2 m bump, which emerges."""
    return _case("lake at rest around an emerged bump", {"x_min": 0.0, "x_max": 25.0, "cells": cells},
                 {"kind": "lake_bump", "eta": 0.1}, solver, order, t_end, precision)


def lake_at_rest_wet_dry(cells=200, schemes=SCHEMES, precisions=("float32", "float64"), t_end=2.0) -> pd.DataFrame:
    """Largest |u| (m/s) and largest change of h (m) over t_end, and the L-infinity distance
    of the final h from SWASHES's emerged-bump lake (an independent program's answer)."""
    ref = swashes_solution(EMERGED_BUMP, cells)
    rows = []
    for precision in precisions:
        for solver, order in schemes:
            for name, make in (("step", step_lake_case), ("emerged bump", bump_lake_case)):
                sol = solve(make(cells, solver, order, precision, t_end))
                h = sol.fields["h"]
                row = {"lake": name, "precision": precision, "solver": solver, "order": order, "cells": cells,
                       "t_end_s": t_end, "Linf_u": float(np.abs(sol.fields["u"]).max()),
                       "Linf_dh": float(np.abs(h[-1] - h[0]).max()), "steps": sol.steps,
                       "mass_error": sol.conservation_error["h"]}
                row["Linf_h_vs_swashes"] = float(np.abs(h[-1] - ref.h).max()) if name == "emerged bump" else np.nan
                rows.append(row)
    return pd.DataFrame(rows)


def observed_orders(df: pd.DataFrame, keys, error="L1_h") -> pd.DataFrame:
    """Adds ``observed_order``: log(e_coarse / e_fine) / log(N_fine / N_coarse) within each group."""
    df = df.copy()
    df["observed_order"] = np.nan
    for _, grp in df.groupby(list(keys)):
        grp = grp.sort_values("cells")
        e = grp[error].to_numpy()
        n = grp["cells"].to_numpy()
        df.loc[grp.index[1:], "observed_order"] = np.log(e[:-1] / e[1:]) / np.log(n[1:] / n[:-1])
    return df


def thacker_period(h0=0.5, a=1.0) -> float:
    return 2.0 * math.pi * a / math.sqrt(2.0 * G * h0)


def thacker_case(cells, solver, order, t_end=None) -> Case:
    """Thacker's oscillating lake on [0, 4] m, run for SWASHES's five periods by default."""
    return _case("Thacker's oscillating lake", {"x_min": 0.0, "x_max": THACKER.length, "cells": cells},
                 {"kind": "thacker"}, solver, order, 5.0 * thacker_period() if t_end is None else t_end)


def thacker_errors(cells_list=(200, 400, 800), schemes=SCHEMES) -> pd.DataFrame:
    rows = []
    for cells in cells_list:
        ref = swashes_solution(THACKER, cells)
        dx = THACKER.length / cells
        for solver, order in schemes:
            sol = solve(thacker_case(cells, solver, order))
            h = sol.final("h")
            rows.append({"solver": solver, "order": order, "cells": cells, "t_s": float(sol.t[-1]),
                         "L1_h": float(np.abs(h - ref.h).sum() * dx),
                         "L1_hu": float(np.abs(h * sol.final("u") - ref.h * ref.u).sum() * dx),
                         "mass_error": sol.conservation_error["h"], "steps": sol.steps})
    return observed_orders(pd.DataFrame(rows), ("solver", "order"))


DRY_STEP = DryBedStepRiemann(h_l=1.0, step=0.2, g=G, x0=0.0)


def dry_bed_step_case(cells, solver, order, t_end=0.5) -> Case:
    return _case("dam break onto a dry bed over a step", {"x_min": -5.0, "x_max": 5.0, "cells": cells},
                 {"kind": "riemann", "x0": 0.0, "left": {"h": DRY_STEP.h_l, "u": 0.0, "b": 0.0},
                  "right": {"h": 0.0, "u": 0.0, "b": DRY_STEP.step}},
                 solver, order, t_end, boundary=("transmissive", "transmissive"))


def dry_bed_step_errors(cells_list=(200, 400, 800), schemes=SCHEMES, t_end=0.5) -> pd.DataFrame:
    """Against the exact solution (``DryBedStepRiemann``; SWASHES has no dry-bed step)."""
    rows = []
    for cells in cells_list:
        for solver, order in schemes:
            sol = solve(dry_bed_step_case(cells, solver, order, t_end))
            h_ex, u_ex = DRY_STEP.sample(sol.x, t_end)
            dx = 10.0 / cells
            h = sol.final("h")
            rows.append({"solver": solver, "order": order, "cells": cells,
                         "L1_h": float(np.abs(h - h_ex).sum() * dx),
                         "L1_hu": float(np.abs(h * sol.final("u") - h_ex * u_ex).sum() * dx),
                         "mass_error": sol.conservation_error["h"]})
    return observed_orders(pd.DataFrame(rows), ("solver", "order"))


def _swashes_riemann_case(case, ref, cells, solver, order) -> Case:
    """A Riemann problem at the middle of SWASHES's domain with its far-field states."""
    x0 = 0.5 * case.length
    initial = {"kind": "riemann", "x0": x0, "left": {"h": float(ref.h[0]), "u": float(ref.u[0]), "b": float(ref.b[0])},
               "right": {"h": float(ref.h[-1]), "u": float(ref.u[-1]), "b": float(ref.b[-1])}}
    return _case(case.name, {"x_min": 0.0, "x_max": case.length, "cells": cells}, initial, solver, order, ref.t,
                 boundary=("transmissive", "transmissive"))


SWASHES_RIEMANN = (RITTER, STOKER, BED_STEP)


def swashes_errors(cells_list=(200, 400, 800), schemes=SCHEMES, cases=SWASHES_RIEMANN) -> pd.DataFrame:
    """Dam breaks of SWASHES (Ritter dry, Stoker wet, over a wet bed step) at SWASHES's own times."""
    rows = []
    for case in cases:
        for cells in cells_list:
            ref = swashes_solution(case, cells)
            dx = case.length / cells
            for solver, order in schemes:
                sol = solve(_swashes_riemann_case(case, ref, cells, solver, order))
                h = sol.final("h")
                rows.append({"problem": case.name, "solver": solver, "order": order, "cells": cells,
                             "t_s": ref.t, "L1_h": float(np.abs(h - ref.h).sum() * dx),
                             "L1_hu": float(np.abs(h * sol.final("u") - ref.h * ref.u).sum() * dx),
                             "mass_error": sol.conservation_error["h"]})
    return observed_orders(pd.DataFrame(rows), ("problem", "solver", "order"))
