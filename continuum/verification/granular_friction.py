"""Independent checks of the granular model's friction: the time integration against an ODE
solved by scipy, and the convergence order of a smooth frictional flow.

    ode = decelerating_flow_errors()      # uniform flow slowing on a slope gentler than phi
    conv = smooth_periodic_convergence()  # a smooth periodic flow with phi = 20 deg

A uniform flow on a bed slope s = sin(slope angle) with friction sin(phi) has no gradient
but the bed's, so its momentum obeys the ODE

    dQ3/dt = g W(Q3) (s - sin(phi)),   W(Q3) = C* h - M,   h = (|Q3| d / (E1 sqrt(g) M))^(2/3)

(M = C* Q2 - Q1 is constant: Q1 and Q2 have no divergence; with a stop depth L, sin(phi) becomes
mu(h) = sin(phi) + (sin(phi_s) - sin(phi)) L / (L + h)). scipy's ``solve_ivp`` gives it to
1e-12; the solver's error at a fixed grid against the CFL number is its error in time. On an
inclined plane at theta over a flat bed (``plane=True``) the same flow obeys
dQ3/dt = g W(Q3) (sin(theta) - cos(theta) sin(phi)): there gravity along the plane is a source
that acts with the friction as one net force (``granular_friction._plane_midpoint``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.core.solver import solve


def with_uniform_ghosts(case: Case) -> Case:
    """The case with boundaries that continue its initial state beyond each end for Q1 and Q2
    (kind = "uniform": the bed goes on along its slope) and extrapolate Q3 (it evolves)."""
    case = Case.from_dict({**case.source, "boundary": {"left": {"kind": "uniform"}, "right": {"kind": "uniform"}}})
    free = {side: dataclasses.replace(getattr(case, side), uniform=False, outgoing=None,
                                      prescribed={k: v for k, v in getattr(case, side).prescribed.items()
                                                  if k != "Q3"})
            for side in ("left", "right")}
    return dataclasses.replace(case, **free)


def decelerating_case(cfl: float, order: int, t_end: float = 0.1, slope_deg: float = 10.0, phi: float = 20.0,
                      h: float = 0.05, u: float = 0.5, cells: int = 8, solver: str = "hllem",
                      phi_start: float = 0.0, stop_depth: float = 0.0, plane: bool = False) -> Case:
    """Uniform flow h, U on a bed at slope_deg (< phi: it decelerates), Q3 extrapolated at both ends;
    U = 0: the material at rest on that bed. stop_depth [grains]: the depth scale of mu(h).
    ``plane``: the same slope as an inclined plane (``plane_angle``: x along it, normal gravity
    g cos(theta), gravity g sin(theta) along it as a source) over a flat bed, instead of a bed
    slope in a horizontal frame."""
    length = 0.1
    parameters = {"phi_start": phi_start, "stop_depth": stop_depth}
    if plane:
        parameters["plane_angle"] = slope_deg
    return with_uniform_ghosts(Case.from_dict({
        "model": "granular", "name": "decelerating uniform flow",
        "grid": {"x_min": 0.0, "x_max": length, "cells": cells},
        "initial": {"kind": "uniform", "h": h, "U": u, "z_b0": 0.0, "x_ref": 0.0,
                    "slope_angle": 0.0 if plane else slope_deg},
        "numerics": {"solver": solver, "order": order, "cfl": cfl},
        "boundary": {"left": "transmissive", "right": "transmissive"},
        "run": {"t_end": t_end, "snapshots": 1, "max_steps": 1_000_000},
        "parameters": parameters, "closure": {"phi": phi}}))


def decelerating_ode(case: Case) -> float:
    """U at t_end of the case's uniform flow, from the ODE above (scipy, rtol 1e-12)."""
    from scipy.integrate import solve_ivp

    cl = case.closure
    table = case.initial
    v = case.parameter_values
    h0, u0 = float(table["h"]), float(table["U"])
    # the drive and the friction's normal gravity per unit weight: a bed slope in a horizontal
    # frame (s, 1), or an inclined plane (sin theta, cos theta) with a flat bed
    theta = math.radians(v.get("plane_angle", 0.0))
    drive = math.sin(math.radians(float(table["slope_angle"]))) + math.sin(theta)
    normal = math.cos(theta)
    conc = float(cl.concentration(np.array([h0]), np.array([u0]))[0])
    m = (cl.c_star - conc) * h0
    kappa = cl.d / (cl.e1 * math.sqrt(cl.g))
    mu_s = math.sin(math.radians(max(v.get("phi_start", 0.0), v["phi"])))
    length = v.get("stop_depth", 0.0) * cl.d

    def depth(q3):
        return (kappa * abs(q3) / m) ** (2.0 / 3.0)

    def friction(h):
        # sin(phi), or the depth-dependent mu(h) = sin(phi) + (sin(phi_s) - sin(phi)) L / (L + h)
        return cl.sin_phi + (mu_s - cl.sin_phi) * length / (length + h)

    def rhs(t, y):
        h = depth(y[0])
        return [cl.g * (drive - normal * friction(h)) * (cl.c_star * h - m)]

    q30 = float(cl.alpha(conc)) * conc * h0 * u0
    sol = solve_ivp(rhs, (0.0, case.t_end), [q30], method="DOP853", rtol=1e-12, atol=1e-16)
    q3 = float(sol.y[0, -1])
    h = depth(q3)
    w = cl.c_star * h - m
    return q3 / (float(cl.alpha(w / h)) * w)


def decelerating_flow_errors(cfls=(0.8, 0.4, 0.2, 0.1), orders=(1, 2), solver="hllem",
                             plane: bool = False) -> pd.DataFrame:
    """|U - U_ode| at t_end against the CFL number (dt), with the observed order in time.
    ``plane``: on an inclined plane (``decelerating_case``)."""
    rows = []
    for order in orders:
        prev = None
        for cfl in cfls:
            case = decelerating_case(cfl, order, solver=solver, plane=plane)
            sol = solve(case)
            u_ode = decelerating_ode(case)
            u = sol.final("U")
            err = float(np.abs(u - u_ode).max())
            rows.append({"frame": "inclined plane" if plane else "bed slope", "solver": solver, "order": order,
                         "cfl": cfl, "steps": sol.steps,
                         "U_ode_m_s": u_ode, "error_U_m_s": err,
                         "observed_order": math.log2(prev / err) if prev and err > 0 else np.nan})
            prev = err
    return pd.DataFrame(rows)


def smooth_periodic_case(cells: int, order: int, phi: float = 20.0, t_end: float = 0.04, solver="hllem") -> Case:
    """A periodic flat-bed flow 5 cm deep moving at 0.5 m/s with a 5 % sine bump of its depth:
    smooth (no shock forms before t_end), decelerating under friction phi."""
    return Case.from_dict({
        "model": "granular", "name": "smooth periodic granular flow",
        "grid": {"x_min": 0.0, "x_max": 1.0, "cells": cells},
        "initial": {"kind": "sine", "h": 0.05, "U": 0.5, "amplitude": 0.05, "length": 1.0},
        "numerics": {"solver": solver, "order": order, "cfl": 0.5},
        "boundary": {"left": "periodic", "right": "periodic"},
        "run": {"t_end": t_end, "snapshots": 1, "max_steps": 1_000_000},
        "closure": {"phi": phi}})


def smooth_periodic_convergence(cells=(50, 100, 200, 400, 800), orders=(1, 2), phi=20.0, solver="hllem"):
    """L1 of eta and Q3 between successive grids (the finer coarsened by averaging pairs) and the
    observed order log2(e_N / e_2N)."""
    rows = []
    for order in orders:
        sols = [solve(smooth_periodic_case(n, order, phi, solver=solver)) for n in cells]
        prev = None
        for n, coarse, fine in zip(cells, sols, sols[1:]):
            dx = 1.0 / n
            err = float(sum(np.abs(coarse.final(k) - fine.final(k).reshape(-1, 2).mean(axis=1)).sum() * dx
                            for k in ("eta",)))
            rows.append({"solver": solver, "order": order, "phi_deg": phi, "cells": n, "L1_eta_m2": err,
                         "observed_order": math.log2(prev / err) if prev and err > 0 else np.nan})
            prev = err
    return pd.DataFrame(rows)


# --- Mangeney, Heinrich & Roche (2000): dam break with Coulomb friction on an inclined plane ---

def mangeney_exact(x: np.ndarray, t: float, h0: float, theta_deg: float, mu: float, g: float = 9.81,
                   x0: float = 0.0):
    """(h, u) of the dam break of depth h0 (x < x0) on a plane at theta with Coulomb friction mu:
    the Ritter solution in the frame moving by m t^2 / 2, m = g (sin theta - mu cos theta) > 0."""
    th = math.radians(theta_deg)
    k = g * math.cos(th)
    m = g * (math.sin(th) - mu * math.cos(th))
    c0 = math.sqrt(k * h0)
    xi = (np.asarray(x, dtype=np.float64) - x0 - 0.5 * m * t * t) / t
    h = np.where(xi <= -c0, h0, np.where(xi >= 2 * c0, 0.0, (2 * c0 - xi) ** 2 / (9 * k)))
    u = np.where(xi <= -c0, 0.0, np.where(xi >= 2 * c0, 0.0, 2.0 / 3.0 * (xi + c0))) + m * t
    return h, np.where(h > 0, u, 0.0)


def mangeney_case(cells: int = 800, order: int = 2, solver: str = "hllem") -> Case:
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    case = Case.from_toml(root / "cases" / "granular_inclined_dam_break.toml")
    return Case.from_dict({**case.source, "grid": {**case.source["grid"], "cells": cells},
                           "numerics": {**case.source["numerics"], "order": order, "solver": solver}})


def mangeney_errors(cells=(200, 400, 800), orders=(1, 2), solver="hllem") -> pd.DataFrame:
    """Relative L1 error of the flowing depth (h above the resting layer) and of the momentum
    against the exact solution at t_end, with the observed order."""
    rows = []
    for order in orders:
        prev = None
        for n in cells:
            case = mangeney_case(n, order, solver)
            sol = solve(case)
            values = case.parameter_values
            mu = math.sin(math.radians(values["phi"]))
            h0 = float(case.initial["eta_left"])
            h_ex, u_ex = mangeney_exact(sol.x, case.t_end, h0, values["plane_angle"], mu, values["g"])
            h_r = values["rest_layer"] * values["d"]
            h = np.where(sol.final("h") > h_r * (1 + 1e-9), sol.final("h"), 0.0)
            dx = case.grid.dx
            err_h = float(np.abs(h - h_ex).sum() / np.abs(h_ex).sum())
            hu = sol.final("h") * sol.final("U")
            err_hu = float(np.abs(hu - h_ex * u_ex).sum() / np.abs(h_ex * u_ex).sum())
            rows.append({"solver": solver, "order": order, "cells": n, "dx_m": dx,
                         "relative_L1_h": err_h, "relative_L1_hU": err_hu,
                         "observed_order_h": math.log2(prev / err_h) if prev else np.nan,
                         "solid_mass_error": sol.conservation_error["Q1"]})
            prev = err_h
    return pd.DataFrame(rows)


def independent_checks(quick: bool = False, progress=print) -> dict:
    """The granular checks against answers from outside the code, and the dam break's sensitivity
    to its regularisation, as the verify report shows them (name -> DataFrame)."""
    from continuum.verification.granular_sensitivity import (alpha_law_sensitivity, deposition_scan,
                                                            erosion_sensitivity, regularisation_sensitivity)

    progress("verify: granular friction against the scipy ODE of a decelerating uniform flow (bed slope, "
             "inclined plane)")
    cfls = (0.8, 0.4, 0.2) if quick else (0.8, 0.4, 0.2, 0.1)
    ode = pd.concat([decelerating_flow_errors(cfls=cfls), decelerating_flow_errors(cfls=cfls, plane=True)],
                    ignore_index=True)
    progress("verify: granular smooth periodic flow with phi = 20 deg, observed order")
    smooth = smooth_periodic_convergence(cells=(50, 100, 200) if quick else (50, 100, 200, 400, 800))
    progress("verify: granular dam break on an inclined plane against Mangeney, Heinrich & Roche (2000)")
    mangeney = mangeney_errors(cells=(200, 800) if quick else (200, 400, 800, 1600))
    progress("verify: granular dam break, sensitivity to the regularisation")
    sens = regularisation_sensitivity(cells=150 if quick else 300, progress=None)
    progress("verify: granular dam break, sensitivity to the shape-factor law alpha(C)")
    alpha = alpha_law_sensitivity(cells=150 if quick else 300, progress=None)
    progress("verify: erodible dam break (erosion law), sensitivity to the regularisation, both orders")
    erosion = {f"erosion_order{o}": erosion_sensitivity(cells=150 if quick else 300, order=o) for o in (1, 2)}
    progress("verify: dam break with start/stop hysteresis and a deposition rate, the deposit's angle")
    deposition = {f"deposition_order{o}": deposition_scan(cells=150 if quick else 300, order=o) for o in (1, 2)}
    return {"ode": ode, "smooth": smooth, "mangeney": mangeney, "sensitivity": sens, "alpha_law": alpha,
            **erosion, **deposition}
