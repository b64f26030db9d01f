"""How much the thesis dam break (cases/granular_dam_break.toml) depends on the model's
regularisation: the resting layer's dilation and thickness, the safety bound on the flowing
depth, and the rigid base. ``granflow continuum verify`` reports the table.

    t = regularisation_sensitivity()    # one row per variant: erosion, peak speed, rest time, slope
    t = alpha_law_sensitivity()         # the same against the shape-factor law alpha(C)

Each variant changes one value by a factor of 10 (or moves the rigid base) from the shipped
case; ``relative_change`` columns are against the baseline row. The issue's requirement is
less than 10 % for the rest parameters and max_flow_depth.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.cases.deposit import deposit_summary
from continuum.core.solver import solve

CASE = Path(__file__).resolve().parents[2] / "cases" / "granular_dam_break.toml"

# (label, [parameters] changes); the baseline is the shipped case (rigid base at z = 0)
VARIANTS = (
    ("baseline (rest_dilation 1e-6, 1 grain, rigid base 0 m)", {}),
    ("rest_dilation x 10 (1e-5)", {"rest_dilation": 1e-5}),
    ("rest_dilation / 10 (1e-7)", {"rest_dilation": 1e-7}),
    ("rest_layer x 10 (10 grains)", {"rest_layer": 10.0}),
    ("rest_layer / 10 (0.1 grain)", {"rest_layer": 0.1}),
    ("no rigid base, max_flow_depth 10 m", {"rigid_base": -1e30, "max_flow_depth": 10.0}),
    ("no rigid base, max_flow_depth 1 m", {"rigid_base": -1e30, "max_flow_depth": 1.0}),
    ("no rigid base, max_flow_depth 100 m", {"rigid_base": -1e30, "max_flow_depth": 100.0}),
    ("rigid base at -1 m (deeper bed)", {"rigid_base": -1.0}),
    ("rigid base at 0.5 m", {"rigid_base": 0.5}),
    ("rigid base at 0.9 m", {"rigid_base": 0.9}),
)
# (label, [closure] changes) for the shape factor alpha(C): the default law (thesis alpha_flow = 0.663,
# dilation_scale 0.1), its scale over two decades, its flowing value, and the constants it replaces
ALPHA_VARIANTS = (
    ("default law: alpha_flow 0.663, dilation_scale 0.1", {}),
    ("dilation_scale 0.01", {"alpha_law": {"alpha_flow": 0.663, "dilation_scale": 0.01}}),
    ("dilation_scale 0.03", {"alpha_law": {"alpha_flow": 0.663, "dilation_scale": 0.03}}),
    ("dilation_scale 0.3", {"alpha_law": {"alpha_flow": 0.663, "dilation_scale": 0.3}}),
    ("dilation_scale 1", {"alpha_law": {"alpha_flow": 0.663, "dilation_scale": 1.0}}),
    ("alpha_flow 0.5", {"alpha_law": {"alpha_flow": 0.5, "dilation_scale": 0.1}}),
    ("alpha_flow 0.935", {"alpha_law": {"alpha_flow": 0.935, "dilation_scale": 0.1}}),
    ("constant alpha_cu = 1 (the former pin)", {"alpha_cu": 1.0}),
    ("constant alpha_cu = 0.663 (no law)", {"alpha_cu": 0.663}),
)
METRICS = ("largest_erosion_m", "largest_speed_m_s", "at_rest_from_s", "deposit_slope_deg")


def sensitivity_case(params: dict, cells: int = 300, order: int = 1, solver: str = "hllem",
                     t_end: float = 1.0, closure: dict | None = None) -> Case:
    src = Case.from_toml(CASE).source
    return Case.from_dict({**src, "grid": {**src["grid"], "cells": cells},
                           "numerics": {**src["numerics"], "order": order, "solver": solver},
                           "run": {**src["run"], "t_end": t_end, "snapshots": 40},
                           "parameters": {**src.get("parameters", {}), **params},
                           "closure": {**src.get("closure", {}), **(closure or {})}})


def regularisation_sensitivity(variants=VARIANTS, cells: int = 300, order: int = 1, solver: str = "hllem",
                               progress=None) -> pd.DataFrame:
    return _table([(label, sensitivity_case(params, cells, order, solver)) for label, params in variants],
                  progress)


def alpha_law_sensitivity(variants=ALPHA_VARIANTS, cells: int = 300, order: int = 1, solver: str = "hllem",
                          progress=None) -> pd.DataFrame:
    """The dam break against the shape-factor law alpha(C) ([closure] changes; the first row is the
    default law), with the largest relative dilation 1 - C/C* of a moving cell over the snapshots."""
    cases = [(label, sensitivity_case({}, cells, order, solver, closure=cl)) for label, cl in variants]
    return _table(cases, progress, dilation=True)


def _table(cases, progress, dilation: bool = False) -> pd.DataFrame:
    rows = []
    for label, case in cases:
        if progress:
            progress(f"verify granular: dam-break sensitivity, {label}")
        sol = solve(case)
        dep = deposit_summary(sol, phi_deg=case.parameter_values["phi"])
        row = {"variant": label, **{k: dep.get(k, np.nan) for k in METRICS}}
        row["at_rest_from_s"] = np.nan if row["at_rest_from_s"] is None else row["at_rest_from_s"]
        if dilation:
            moving = np.abs(sol.fields["U"]) > 1e-6
            x = 1.0 - sol.fields["C"][moving] / case.closure.c_star
            row["largest_moving_dilation"] = float(x.max()) if x.size else 0.0
        rows.append(row)
    t = pd.DataFrame(rows)
    base = t.iloc[0]
    for k in METRICS:
        t[f"change_{k}"] = (t[k] - base[k]) / abs(base[k]) if base[k] else np.nan
    return t
