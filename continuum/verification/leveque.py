"""LeVeque's (1998) perturbation over a bump, t = 0.2 s, against PyClaw (``pyclaw_oracle``).

    leveque_pyclaw_errors((200, 400, 800))   # L1 error of eta against PyClaw's fine run

The reference is PyClaw's f-wave solver on ``reference_cells`` cells, averaged onto each
coarse grid; L1 errors sum |eta - eta_ref| dx in m^2, with observed orders (the hump starts
with jumps, so about 1 is expected at every order). The reference's own error is given by
the distance between PyClaw's and our second-order Osher on the reference grid
(``L1_reference_grids``), which bounds what the coarse errors can show.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from continuum.core.solver import solve
from continuum.verification.pyclaw_oracle import leveque_reference
from continuum.verification.shallow_water import SCHEMES, leveque_case
from continuum.verification.tables import md_table
from continuum.verification.wet_dry import observed_orders


def leveque_pyclaw_errors(cells_list=(200, 400, 800), schemes=SCHEMES, reference_cells: int = 6400,
                          epsilon: float = 0.2) -> pd.DataFrame:
    for n in cells_list:
        if reference_cells % n:
            raise ValueError(f"reference_cells = {reference_cells} must be a multiple of every cell count; {n} is not")
    _, eta_ref = leveque_reference(reference_cells, epsilon)
    ours_fine = solve(leveque_case(epsilon, reference_cells, "osher", 2)).final("eta")
    ref_gap = float(np.abs(ours_fine - eta_ref).sum() * 2.0 / reference_cells)
    rows = []
    for n in cells_list:
        ref = eta_ref.reshape(n, -1).mean(axis=1)
        for solver, order in schemes:
            sol = solve(leveque_case(epsilon, n, solver, order))
            rows.append({"solver": solver, "order": order, "cells": n, "reference_cells": reference_cells,
                         "L1_eta": float(np.abs(sol.final("eta") - ref).sum() * 2.0 / n),
                         "L1_reference_grids": ref_gap})
    return observed_orders(pd.DataFrame(rows), ("solver", "order"), error="L1_eta")


def leveque_section(errors: pd.DataFrame | None, note: str = "") -> str:
    head = "## LeVeque (1998): perturbation over a bump, t = 0.2 s, against PyClaw\n\n"
    if errors is None:
        return head + f"Not run: {note}.\n"
    return head + f"""PyClaw's classic f-wave solver (second order, MC limiter) on
{int(errors.reference_cells.max())} cells, averaged onto each grid; L1 error of eta in m^2.
`L1_reference_grids`: PyClaw against our second-order Osher on the reference grid.

{md_table(errors)}
"""
