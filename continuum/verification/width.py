"""Channels of variable width B(x), against exact and independent answers.

    lake_in_contraction()              # lakes at rest in a stepped, contracting channel: round-off
    contraction_errors((100, 200, 400))  # frictionless steady flow through a contraction vs Bernoulli
    macdonald_errors((100, 200, 400))    # SWASHES's MacDonald pseudo-2D channel (width, bed, Manning)

Errors are L1 norms sum |h - h_ref| dx in m^2 over the domain, with the observed order
log2(e_N / e_2N) between successive resolutions (``wet_dry.observed_orders``).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from continuum.cases.case import Case
from continuum.core.solver import solve
from continuum.verification.swashes_oracle import MACDONALD_B1, swashes_solution
from continuum.verification.wet_dry import SCHEMES, observed_orders

G = 9.81
# a channel narrowing from 2 m to 1 m in two steps and a slope, over a bed with a bump
STEPPED_WIDTH = [[0.0, 2.0], [3.0, 2.0], [3.0, 1.5], [5.0, 1.5], [6.0, 1.0], [8.0, 1.0], [8.0, 1.8], [10.0, 1.8]]


def _bump(x):
    return np.maximum(0.0, 0.2 - 0.05 * (x - 5.0) ** 2)


def lake_case(cells, solver, order, precision="float64", t_end=2.0) -> Case:
    x = np.linspace(0.0, 10.0, 201)
    return Case.from_dict({
        "model": "shallow_water", "name": "lake at rest in a contracting channel",
        "grid": {"x_min": 0.0, "x_max": 10.0, "cells": cells},
        "initial": {"kind": "profile", "eta": 0.5, "b": [[float(a), float(v)] for a, v in zip(x, _bump(x))]},
        "geometry": {"width": STEPPED_WIDTH},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9, "precision": precision},
        "boundary": {"left": "wall", "right": "wall"}, "run": {"t_end": t_end, "snapshots": 1},
    })


def granular_rest_case(cells, solver, order, t_end=2.0) -> Case:
    """The pile of cases/granular_pile_below_friction.toml (flanks 8 deg, friction 20 deg) in the
    same stepped, contracting channel (on [-1, 1] m)."""
    return Case.from_dict({
        "model": "granular", "name": "granular pile at rest in a contracting channel",
        "grid": {"x_min": -1.0, "x_max": 1.0, "cells": cells},
        "initial": {"kind": "pile", "slope_angle": 5.0, "flank_angle": 8.0, "height": 0.1, "top_width": 0.2},
        "geometry": {"width": [[0.2 * a - 1.0, b] for a, b in STEPPED_WIDTH], "rigid_base": -0.3},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": "transmissive", "right": "transmissive"}, "run": {"t_end": t_end, "snapshots": 2},
    })


def lake_in_contraction(cells=200, schemes=SCHEMES, precisions=("float32", "float64"), t_end=2.0) -> pd.DataFrame:
    """Largest |u| (m/s) and change of h (m) over t_end of a lake at rest (eta = 0.5 m over the
    SWASHES bump) in the stepped channel, and of the granular pile at rest in it."""
    rows = []
    for solver, order in schemes:
        for precision in precisions:
            sol = solve(lake_case(cells, solver, order, precision, t_end))
            h = sol.fields["h"]
            rows.append({"model": "shallow_water", "precision": precision, "solver": solver, "order": order,
                         "cells": cells, "Linf_u": float(np.abs(sol.fields["u"]).max()),
                         "Linf_dh": float(np.abs(h[-1] - h[0]).max()), "mass_error": sol.conservation_error["h"]})
        sol = solve(granular_rest_case(cells, solver, order, t_end))
        eta = sol.fields["eta"]
        rows.append({"model": "granular", "precision": "float64", "solver": solver, "order": order, "cells": cells,
                     "Linf_u": float(np.abs(sol.fields["U"]).max()), "Linf_dh": float(np.abs(eta - eta[0]).max()),
                     "mass_error": sol.conservation_error["Q1"]})
    return pd.DataFrame(rows)


# --- frictionless steady flow through a smooth contraction -----------------------------------

CONTRACTION = {"length": 20.0, "discharge": 1.0, "h_out": 1.0}   # m, m^3/s, m


def contraction_width(x):
    """2 m narrowing smoothly to 1.4 m at the middle of the 20 m channel and back."""
    return 2.0 - 0.6 * np.exp(-((x - 10.0) / 3.0) ** 2)


def contraction_exact(x, q=CONTRACTION["discharge"], h_out=CONTRACTION["h_out"], length=CONTRACTION["length"]):
    """Subcritical depth through the contraction: the discharge q = B h u and the energy
    u^2/2 + g h are uniform (flat bed, no friction), the energy set by the outlet depth.
    Solved by bracketing the subcritical root above the critical depth (scipy.brentq)."""
    b_out = float(contraction_width(length))
    energy = 0.5 * (q / (b_out * h_out)) ** 2 + G * h_out
    out = np.empty_like(np.asarray(x, dtype=np.float64))
    for k, b in enumerate(contraction_width(np.asarray(x))):
        h_crit = (q * q / (G * b * b)) ** (1.0 / 3.0)
        if 1.5 * G * h_crit > energy:
            raise ValueError("the contraction chokes the flow: no subcritical steady state")
        out[k] = brentq(lambda h: 0.5 * (q / (b * h)) ** 2 + G * h - energy, h_crit, energy / G, xtol=1e-15)
    return out


def _width_table(fn, x_min, x_max, points=801):
    x = np.linspace(x_min, x_max, points)
    return [[float(a), float(v)] for a, v in zip(x, fn(x))]


def contraction_case(cells, solver="hllem", order=2, t_end=120.0) -> Case:
    """Started from the exact depth sampled on 401 points (the inflow holds the discharge, the
    outlet its depth, and both reflect waves: a transient from a state far from the steady one
    would ring for minutes in this frictionless channel); t_end: about 17 transits of the slowest
    wave, for the scheme to settle on its own steady state."""
    length, q, h_out = CONTRACTION["length"], CONTRACTION["discharge"], CONTRACTION["h_out"]
    b_in = float(contraction_width(0.0))
    xs = np.linspace(0.0, length, 401)
    return Case.from_dict({
        "model": "shallow_water", "name": "steady flow through a contraction",
        "grid": {"x_min": 0.0, "x_max": length, "cells": cells},
        "initial": {"kind": "profile", "h": [[float(a), float(v)] for a, v in zip(xs, contraction_exact(xs))],
                    "discharge": q},
        "geometry": {"width": _width_table(contraction_width, 0.0, length)},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": {"kind": "inflow", "hu": q / b_in}, "right": {"kind": "inflow", "h": h_out}},
        "run": {"t_end": t_end, "snapshots": 1},
    })


def contraction_errors(cells_list=(100, 200, 400), schemes=SCHEMES) -> pd.DataFrame:
    rows = []
    for cells in cells_list:
        for solver, order in schemes:
            sol = solve(contraction_case(cells, solver, order))
            h = sol.final("h")
            ref = contraction_exact(sol.x)
            dx = CONTRACTION["length"] / cells
            width = np.diff(_integral(contraction_width, sol.x, dx)) / dx
            rows.append({"solver": solver, "order": order, "cells": cells, "L1_h": float(np.abs(h - ref).sum() * dx),
                         "Linf_h": float(np.abs(h - ref).max()),
                         "discharge_spread": float(np.ptp(width * h * sol.final("u")))})
    return observed_orders(pd.DataFrame(rows), ("solver", "order"))


def _integral(fn, centres, dx, sub=64):
    """int fn over the cell faces' partition (midpoint rule on sub-cells): the cells' widths."""
    faces = np.concatenate([[centres[0] - 0.5 * dx], centres + 0.5 * dx])
    s = (np.arange(sub) + 0.5) / sub
    means = np.array([fn(a + dx * s).mean() for a in faces[:-1]])
    return np.concatenate([[0.0], np.cumsum(means * dx)])


# --- SWASHES's MacDonald pseudo-2D channel ----------------------------------------------------

MACDONALD = {"discharge": 20.0, "manning": 0.03}   # m^3/s, s m^-1/3 (the SWASHES header says so)


def macdonald_width(x):
    """Width B1 of SWASHES's short rectangular channel: 10 - 5 exp(-10 (x/200 - 1/2)^2) m."""
    return 10.0 - 5.0 * np.exp(-10.0 * (np.asarray(x) / 200.0 - 0.5) ** 2)


def _extended(x, v, x_min, x_max):
    """A table of SWASHES's centre values, extended linearly to the domain's ends."""
    lo = v[0] + (v[1] - v[0]) * (x_min - x[0]) / (x[1] - x[0])
    hi = v[-1] + (v[-1] - v[-2]) * (x_max - x[-1]) / (x[-1] - x[-2])
    return [[x_min, float(lo)]] + [[float(a), float(b)] for a, b in zip(x, v)] + [[x_max, float(hi)]]


def macdonald_case(cells, solver="hllem", order=2, t_end=600.0, ref=None) -> Case:
    """SWASHES's subcritical flow through the B1 contraction with Manning friction (R = B h /
    (B + 2 h)), its bed from SWASHES's table, started from SWASHES's depth with the discharge in
    every section; inflow of the discharge on the left, the outlet depth on the right."""
    ref = swashes_solution(MACDONALD_B1, cells) if ref is None else ref
    length = MACDONALD_B1.length
    b_in = float(macdonald_width(0.0))
    h_out = float(ref.h[-1] + (ref.h[-1] - ref.h[-2]) * 0.5)
    return Case.from_dict({
        "model": "shallow_water", "name": "MacDonald pseudo-2D subcritical channel (SWASHES)",
        "grid": {"x_min": 0.0, "x_max": length, "cells": cells},
        "initial": {"kind": "profile", "h": _extended(ref.x, ref.h, 0.0, length),
                    "b": _extended(ref.x, ref.b, 0.0, length), "discharge": MACDONALD["discharge"]},
        "geometry": {"width": _width_table(macdonald_width, 0.0, length)},
        "parameters": {"manning": MACDONALD["manning"], "side_walls": 1.0},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": {"kind": "inflow", "hu": MACDONALD["discharge"] / b_in},
                     "right": {"kind": "inflow", "h": h_out}},
        "run": {"t_end": t_end, "snapshots": 1},
    })


def macdonald_errors(cells_list=(100, 200, 400), schemes=SCHEMES) -> pd.DataFrame:
    rows = []
    for cells in cells_list:
        ref = swashes_solution(MACDONALD_B1, cells)
        dx = MACDONALD_B1.length / cells
        for solver, order in schemes:
            sol = solve(macdonald_case(cells, solver, order, ref=ref))
            h = sol.final("h")
            discharge = macdonald_width(sol.x) * h * sol.final("u")
            rows.append({"solver": solver, "order": order, "cells": cells, "L1_h": float(np.abs(h - ref.h).sum() * dx),
                         "Linf_h": float(np.abs(h - ref.h).max()),
                         "discharge_error": float(np.abs(discharge - MACDONALD["discharge"]).max()),
                         "steps": sol.steps})
    return observed_orders(pd.DataFrame(rows), ("solver", "order"))


def width_checks(quick: bool = False, progress=print) -> dict:
    """The verify suite's variable-width runs: name -> DataFrame."""
    cells = (100, 200, 400)
    progress("verify: lakes at rest in a stepped, contracting channel (shallow water and granular)")
    lakes = lake_in_contraction(cells=100 if quick else 200, t_end=0.5 if quick else 2.0)
    progress(f"verify: steady flow through a contraction against Bernoulli at {cells} cells")
    contraction = contraction_errors(cells)
    progress(f"verify: SWASHES's MacDonald pseudo-2D channel at {cells} cells")
    macdonald = macdonald_errors(cells)
    return {"lakes": lakes, "contraction": contraction, "macdonald": macdonald}


def width_section(width: dict) -> str:
    """The verify report's section on channels of variable width."""
    from continuum.verification.tables import md_table

    lakes = width["lakes"]
    return f"""## Channels of variable width B(x)

Lakes at rest in a channel narrowing from 2 m to 1 m in two steps and a slope, then widening
in a step to 1.8 m (shallow water: eta = 0.5 m over SWASHES's bump; granular: the 8 deg pile on
a 5 deg bed, friction 20 deg): largest |u| (m/s) and change of h or eta (m):

{md_table(lakes[["model", "precision", "solver", "order", "Linf_u", "Linf_dh"]], "{:.3e}")}

Frictionless steady flow (1 m^3/s) through a smooth contraction (2 m to 1.4 m) over a flat bed,
outlet depth 1 m, against the exact depth from Bernoulli and the discharge (scipy's brentq); L1
in m^2, the spread of the cells' discharges B h u in m^3/s:

{md_table(width["contraction"][["solver", "order", "cells", "L1_h", "Linf_h", "discharge_spread", "observed_order"]])}

SWASHES's MacDonald pseudo-2D subcritical channel (B1 = 10 - 5 exp(-10 (x/200 - 1/2)^2) m, Manning
n = 0.03 with R = B h / (B + 2 h), 20 m^3/s, near critical in the narrows), steady state after
600 s, against SWASHES's depth; L1 in m^2, largest error of the discharge B h u in m^3/s:

{md_table(width["macdonald"][["solver", "order", "cells", "L1_h", "Linf_h", "discharge_error", "observed_order"]])}
"""
