"""How much the thesis dam break (cases/granular_dam_break.toml) depends on the model's
regularisation: the resting layer's dilation and thickness, the safety bound on the flowing
depth, and the rigid base. ``granflow continuum verify`` reports the table.

    t = regularisation_sensitivity()    # one row per variant: erosion, peak speed, rest time, slope
    t = alpha_law_sensitivity()         # the same against the shape-factor law alpha(C)
    t = erosion_sensitivity(order=1)    # the same with the erosion law (granular_dam_break_erodible.toml)
    t = deposition_scan(order=1)        # the deposit against the deposition rate and the static angle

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
EROSION_CASE = CASE.with_name("granular_dam_break_erodible.toml")
HYSTERESIS_CASE = CASE.with_name("granular_dam_break_hysteresis.toml")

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
# the erosion cases' resting layer is 0.3 grain (their case files say why); these rows show where
# the regularisation stops being one: the registry's 1-grain default, and a 10-grain (7.5 mm) sheet,
# which is as deep as the collapse's front and slows it (not part of the factor-10 requirement)
THICK_RESTING_LAYERS = (
    ("1-grain resting layer (the registry default, these cases' former value)", {"rest_layer": 1.0}),
    ("10-grain resting layer (7.5 mm)", {"rest_layer": 10.0}),
)
# the erodible dam break: the requirement (< 10 % for factors of 10 in the rest parameters
# and max_flow_depth; the rigid base matters only where the flow reaches it)
EROSION_VARIANTS = (
    ("baseline (erosion_speed 1 m/s, rest_dilation 1e-6, rest_layer 0.3 grain, max_flow_depth 10 m, rigid base 0 m)",
     {}),
    ("rest_dilation x 10 (1e-5)", {"rest_dilation": 1e-5}),
    ("rest_dilation / 10 (1e-7)", {"rest_dilation": 1e-7}),
    ("rest_layer x 10 (3 grains)", {"rest_layer": 3.0}),
    ("rest_layer / 10 (0.03 grain)", {"rest_layer": 0.03}),
    *THICK_RESTING_LAYERS,
    ("max_flow_depth / 10 (1 m)", {"max_flow_depth": 1.0}),
    ("max_flow_depth x 10 (100 m)", {"max_flow_depth": 100.0}),
    ("no rigid base", {"rigid_base": -1e30}),
    ("rigid base at -1 m", {"rigid_base": -1.0}),
    ("rigid base at 0.97 m (reached)", {"rigid_base": 0.97}),
)
# the erodible dam break of a material with start/stop hysteresis (phi 20, phi_start 25 deg) and a
# deposition rate (cases/granular_dam_break_hysteresis.toml): the deposit against the rate v_d and
# the static angle, then the regularisation at the shipped v_d
DEPOSITION_VARIANTS = (
    ("shipped: phi_start 25 deg, deposition_speed 10 m/s, stop_depth 2 grains, rest_layer 0.3 grain", {}),
    ("stop_depth 0 (dynamic friction independent of the depth)", {"stop_depth": 0.0}),
    ("stop_depth 4 grains", {"stop_depth": 4.0}),
    ("deposition_speed 0 (deposition only where the closure's layer ends)", {"deposition_speed": 0.0}),
    ("deposition_speed 1 m/s", {"deposition_speed": 1.0}),
    ("deposition_speed 3 m/s", {"deposition_speed": 3.0}),
    ("deposition_speed 30 m/s", {"deposition_speed": 30.0}),
    ("phi_start 22 deg", {"phi_start": 22.0}),
    ("no hysteresis (phi_start = phi)", {"phi_start": 0.0}),
    ("rest_dilation x 10 (1e-5)", {"rest_dilation": 1e-5}),
    ("rest_dilation / 10 (1e-7)", {"rest_dilation": 1e-7}),
    ("rest_layer x 10 (3 grains)", {"rest_layer": 3.0}),
    ("rest_layer / 10 (0.03 grain)", {"rest_layer": 0.03}),
    *THICK_RESTING_LAYERS,
    ("max_flow_depth x 10 (100 m)", {"max_flow_depth": 100.0}),
)
# time to rest under the law: thin surface layers keep creeping at mm/s on a deposit at its
# friction angle, so |U| < 1e-6 m/s is not reached; the collapse has stopped when the kinetic
# energy sum(C h U^2) stays below this fraction of its peak
KINETIC_REST_FRACTION = 1e-4
# the flowing body: layers thicker than this many grains (the peak |U| over all cells can be the
# tip of the front, a layer as thin as the resting one, whose speed follows that thickness)
BODY_GRAINS = 10.0
EROSION_METRICS = ("largest_erosion_m", "largest_speed_m_s", "largest_body_speed_m_s", "kinetic_rest_from_s",
                   "deposit_slope_deg")


def sensitivity_case(params: dict, cells: int = 300, order: int = 1, solver: str = "hllem",
                     t_end: float = 1.0, closure: dict | None = None, case: Path = CASE) -> Case:
    src = Case.from_toml(case).source
    return Case.from_dict({**src, "grid": {**src["grid"], "cells": cells},
                           "numerics": {**src["numerics"], "order": order, "solver": solver},
                           # a snapshot every 0.05 s at most (the peak speed is read from them)
                           "run": {**src["run"], "t_end": t_end, "snapshots": max(40, round(20 * t_end))},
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


def erosion_sensitivity(variants=EROSION_VARIANTS, cells: int = 300, order: int = 1, solver: str = "hllem",
                        t_end: float = 2.0, progress=None) -> pd.DataFrame:
    """The erodible dam break (cases/granular_dam_break_erodible.toml) against the regularisation,
    with the time after which its kinetic energy stays below KINETIC_REST_FRACTION of the peak."""
    cases = [(label, sensitivity_case(params, cells, order, solver, t_end=t_end, case=EROSION_CASE))
             for label, params in variants]
    return _table(cases, progress, metrics=EROSION_METRICS)


def deposition_scan(variants=DEPOSITION_VARIANTS, cells: int = 300, order: int = 1, solver: str = "hllem",
                    t_end: float = 15.0, progress=None) -> pd.DataFrame:
    """The hysteresis dam break (cases/granular_dam_break_hysteresis.toml) against the deposition
    rate, the static angle and the regularisation, with the surface angles between which its
    deposit must lie: the model's friction is sin(angle), so a surface holds at rest up to
    tan(slope) = sin(phi_start) and a moving layer decelerates below tan(slope) = sin(phi)."""
    cases = [(label, sensitivity_case(params, cells, order, solver, t_end=t_end, case=HYSTERESIS_CASE))
             for label, params in variants]
    t = _table(cases, progress, metrics=EROSION_METRICS)
    stop, start = [], []
    for _, case in cases:
        v = case.parameter_values
        stop.append(np.degrees(np.arctan(np.sin(np.radians(v["phi"])))))
        start.append(np.degrees(np.arctan(np.sin(np.radians(max(v["phi"], v.get("phi_start", 0.0)))))))
    t["stop_surface_angle_deg"] = stop
    t["start_surface_angle_deg"] = start
    t["deposit_between_angles"] = (t["deposit_slope_deg"] >= t["stop_surface_angle_deg"]) & \
        (t["deposit_slope_deg"] <= t["start_surface_angle_deg"])
    return t


def _kinetic_rest_from(sol) -> float:
    f = sol.fields
    ke = (f["C"] * f["h"] * f["U"] ** 2).sum(axis=1)
    moving = np.nonzero(ke >= KINETIC_REST_FRACTION * ke.max())[0]
    last = moving[-1] if moving.size else -1
    return float(sol.t[last + 1]) if last + 1 < sol.t.size else np.nan


def _table(cases, progress, dilation: bool = False, metrics=METRICS) -> pd.DataFrame:
    rows = []
    for label, case in cases:
        if progress:
            progress(f"verify granular: dam-break sensitivity, {label}")
        sol = solve(case)
        dep = deposit_summary(sol, phi_deg=case.parameter_values["phi"])
        row = {"variant": label, **{k: dep.get(k, np.nan) for k in METRICS if k in dep}}
        row["at_rest_from_s"] = np.nan if row["at_rest_from_s"] is None else row["at_rest_from_s"]
        if "kinetic_rest_from_s" in metrics:
            row["kinetic_rest_from_s"] = _kinetic_rest_from(sol)
            body = sol.fields["h"] > BODY_GRAINS * case.closure.d
            row["largest_body_speed_m_s"] = float(np.abs(sol.fields["U"][body]).max()) if body.any() else 0.0
            row["largest_final_speed_m_s"] = dep["largest_final_speed_m_s"]
            row["solid_mass_relative_error"] = dep["solid_mass_relative_error"]
        if dilation:
            moving = np.abs(sol.fields["U"]) > 1e-6
            x = 1.0 - sol.fields["C"][moving] / case.closure.c_star
            row["largest_moving_dilation"] = float(x.max()) if x.size else 0.0
        rows.append(row)
    t = pd.DataFrame(rows)
    base = t.iloc[0]
    for k in metrics:
        t[f"change_{k}"] = (t[k] - base[k]) / abs(base[k]) if base[k] else np.nan
    return t
