"""Steady flows over a bump, against exact answers: the solver run to its steady state.

    steady_bump_errors((200, 400, 800))   # L1 errors of h and q, observed orders
    exact_depth(SUBCRITICAL, x)           # the Bernoulli + mass solution, solved here with scipy

A steady frictionless flow over a bed b(x) carries one discharge q = h u everywhere and,
where it is smooth, one head H = h + q^2 / (2 g h^2) + b. Each x then has two depths, a
subcritical and a supercritical one, which meet at the critical depth h_c = (q^2 / g)^(1/3)
when H - b equals the critical specific energy 3 h_c / 2. Which branch holds where is set
by the boundaries:

- subcritical: H from the outflow depth, subcritical everywhere;
- supercritical: H from the inflow depth, supercritical everywhere;
- transcritical: the flow is critical at the crest (H = b_max + 3 h_c / 2), subcritical
  upstream, supercritical downstream;
- transcritical with a hydraulic jump: as above up to a jump at x_s, where the momentum
  flux q^2 / h + g h^2 / 2 of the supercritical depth equals that of the subcritical depth
  carried upstream from the outflow depth; subcritical after it.

SWASHES (Delestre et al. 2013, an independent program; ``swashes_oracle``) has the first,
third and fourth of these on its 25 m channel with the bump max(0, 0.2 - 0.05 (x - 10)^2):
it is the oracle there, and the solve in this file is checked against it. The supercritical
flow (the discharge and inflow depth of Goutal and Maurel 1997) has only the solve here.

Every run starts from SWASHES's lake at rest (or a lower one, see ``BumpFlow.eta0``) and is
run to t_end; the table reports how far from steady it still is (the largest rate of change
of h over the last tenth of the run, m/s) next to its errors. L1 errors are sum |.| dx over
the domain, in m^2 for h and m^3/s for the discharge hu; the reference values are point
values at the cell centres, like SWASHES's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from continuum.cases.case import Case
from continuum.cases.initial import swashes_bump_bed
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.verification.swashes_oracle import SwashesCase, swashes_solution
from continuum.verification.tables import md_table
from continuum.verification.wet_dry import observed_orders

G = 9.81
SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]
LENGTH = 25.0      # m, SWASHES's channel [0, 25]
CREST_X = 10.0     # m
CREST_B = 0.2      # m


@dataclass(frozen=True)
class BumpFlow:
    """One steady flow over the SWASHES bump: discharge q (m^2/s), the depth a boundary
    prescribes (m), the boundaries that carry them, and the lake level eta0 (m) it starts from."""

    name: str
    regime: str            # subcritical | supercritical | transcritical | jump
    q: float
    h_boundary: float      # outflow depth (subcritical, jump, transcritical's start) or inflow depth (supercritical)
    eta0: float
    t_end: float           # s, long enough for the transient to leave (checked by the residual column)
    swashes: SwashesCase | None = None

    def boundary(self) -> dict:
        if self.regime == "supercritical":   # everything enters: q and h in, nothing prescribed out
            return {"left": {"kind": "inflow", "hu": self.q, "h": self.h_boundary}, "right": "transmissive"}
        if self.regime == "transcritical":   # the crest controls: the outflow is supercritical, free
            return {"left": {"kind": "inflow", "hu": self.q}, "right": "transmissive"}
        return {"left": {"kind": "inflow", "hu": self.q}, "right": {"kind": "inflow", "h": self.h_boundary}}


SUBCRITICAL = BumpFlow("subcritical flow over a bump", "subcritical", 4.42, 2.0, 2.0, 400.0,
                       SwashesCase("subcritical flow over a bump", 1, 1, 1, LENGTH))
# SWASHES prescribes h_out = 0.66 m only while the outflow is subcritical; our outflow is free
# from the start, so the run starts from a lake below the supercritical tail depth (0.41 m)
# and the spill over the crest pushes it out; the steady state is the crest-controlled one.
TRANSCRITICAL = BumpFlow("transcritical flow over a bump", "transcritical", 1.53, 0.66, 0.3, 60.0,
                         SwashesCase("transcritical flow over a bump", 1, 1, 2, LENGTH))
JUMP = BumpFlow("transcritical flow with a hydraulic jump", "jump", 0.18, 0.33, 0.33, 400.0,
                SwashesCase("transcritical flow with a hydraulic jump", 1, 1, 3, LENGTH))
SUPERCRITICAL = BumpFlow("supercritical flow over a bump", "supercritical", 25.0567, 2.0, 2.0, 15.0)
FLOWS = (SUBCRITICAL, TRANSCRITICAL, JUMP, SUPERCRITICAL)


# --- the exact steady state -----------------------------------------------------

def critical_depth(q: float, g: float = G) -> float:
    return (q * q / g) ** (1.0 / 3.0)


def specific_energy(h, q: float, g: float = G):
    return h + q * q / (2.0 * g * h * h)


def momentum_flux(h, q: float, g: float = G):
    return q * q / h + 0.5 * g * h * h


def branch_depth(q: float, energy: float, branch: str, g: float = G) -> float:
    """The depth with specific energy ``energy`` (m) on the ``branch`` (sub- or supercritical)."""
    hc = critical_depth(q, g)
    e_c = 1.5 * hc
    if energy < e_c * (1.0 - 1e-12):
        raise ValueError(f"specific energy {energy:.6g} m is below the critical {e_c:.6g} m for q = {q:g} m^2/s: "
                         "no steady smooth flow")
    if energy <= e_c * (1.0 + 1e-14):
        return hc

    def f(h):
        return specific_energy(h, q, g) - energy

    if branch == "subcritical":
        return brentq(f, hc, energy + hc, xtol=1e-15, rtol=1e-15)   # h < E on this branch
    if branch == "supercritical":
        lo = q / math.sqrt(2.0 * g * energy)   # E > q^2 / (2 g h^2) there, so h > lo
        return brentq(f, lo, hc, xtol=1e-15, rtol=1e-15)
    raise ValueError(f"branch = {branch!r}; allowed: subcritical, supercritical")


def _depths(q: float, head: float, b: np.ndarray, branch: str) -> np.ndarray:
    return np.array([branch_depth(q, head - bi, branch) for bi in b])


def jump_position(flow: BumpFlow, bed=swashes_bump_bed, x_end: float = LENGTH) -> float:
    """Where the supercritical depth below the crest jumps to the subcritical depth carried up
    from the outflow (equal momentum fluxes), in m. The subcritical branch exists only where
    the bed is low enough (H_down - b >= 3 h_c / 2); at its upstream end its depth is h_c, where
    the momentum flux is least, so the supercritical flux is larger there and smaller at the end."""
    q = flow.q
    e_c = 1.5 * critical_depth(q)
    head_up = CREST_B + e_c
    head_down = specific_energy(flow.h_boundary, q)

    def bed_at(x):
        return float(bed(np.array([x]))[0])

    def mismatch(x):
        b = bed_at(x)
        return (momentum_flux(branch_depth(q, head_up - b, "supercritical"), q)
                - momentum_flux(branch_depth(q, head_down - b, "subcritical"), q))

    if head_down - bed_at(x_end) < e_c:
        raise ValueError(f"{flow.name}: the outflow depth {flow.h_boundary} m cannot carry q = {q} m^2/s subcritically")
    low = head_down - e_c   # the highest bed under which the subcritical branch exists
    x_lo = CREST_X if CREST_B <= low else brentq(lambda x: bed_at(x) - low, CREST_X, x_end, xtol=1e-14)
    x_lo += 1e-12
    if mismatch(x_lo) < 0 or mismatch(x_end) > 0:
        raise ValueError(f"{flow.name}: no hydraulic jump between the crest and the outflow")
    return brentq(mismatch, x_lo, x_end, xtol=1e-13)


def exact_depth(flow: BumpFlow, x: np.ndarray, bed=swashes_bump_bed) -> np.ndarray:
    """The exact steady depth h(x) (m) of ``flow`` at the points x."""
    x = np.asarray(x, dtype=float)
    b = bed(x)
    q = flow.q
    if flow.regime in ("subcritical", "supercritical"):
        head = specific_energy(flow.h_boundary, q)
        return _depths(q, head, b, flow.regime)
    head_up = CREST_B + 1.5 * critical_depth(q)
    h = np.where(x < CREST_X, _depths(q, head_up, b, "subcritical"), 0.0)
    down = x >= CREST_X
    h[down] = _depths(q, head_up, b[down], "supercritical")
    if flow.regime == "jump":
        after = x >= jump_position(flow, bed)
        h[after] = _depths(q, specific_energy(flow.h_boundary, q), b[after], "subcritical")
    elif flow.regime != "transcritical":
        raise ValueError(f"regime = {flow.regime!r}; allowed: subcritical, supercritical, transcritical, jump")
    return h


# --- the solver run to its steady state ----------------------------------------------

def bump_case(flow: BumpFlow, cells: int, solver: str, order: int, t_end: float | None = None,
              snapshots: int = 10) -> Case:
    return Case.from_dict({
        "model": "shallow_water", "name": flow.name,
        "grid": {"x_min": 0.0, "x_max": LENGTH, "cells": cells},
        "initial": {"kind": "lake_bump", "eta": flow.eta0},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": flow.boundary(),
        "run": {"t_end": flow.t_end if t_end is None else t_end, "snapshots": snapshots},
        "parameters": {"g": G},
    })


def steady_bump_errors(cells_list=(200, 400, 800), schemes=SCHEMES, flows=FLOWS) -> pd.DataFrame:
    """L1 errors at t_end of h (m^2) against the oracle (SWASHES where it has the flow, else the
    Bernoulli solve) and against the Bernoulli solve, of hu (m^3/s) against q, with their observed
    orders; how far the Bernoulli solve is from SWASHES (largest distance in m, and the number of
    cells further than 1e-5 m apart: SWASHES places the jump up to a cell later); how steady the
    run is (dh_dt_end, m/s)."""
    rows = []
    for flow in flows:
        for cells in cells_list:
            x = (np.arange(cells) + 0.5) * (LENGTH / cells)
            h_bernoulli = exact_depth(flow, x)
            if flow.swashes is not None:
                h_ref, oracle = swashes_solution(flow.swashes, cells).h, "SWASHES"
                apart = np.abs(h_bernoulli - h_ref)
                vs_swashes, cells_apart = float(apart.max()), int((apart > 1e-5).sum())
            else:
                h_ref, oracle, vs_swashes, cells_apart = h_bernoulli, "Bernoulli (scipy)", np.nan, -1
            dx = LENGTH / cells
            for solver, order in schemes:
                sol = solve(bump_case(flow, cells, solver, order))
                h = sol.fields["h"]
                hu = h * sol.fields["u"]
                rows.append({"flow": flow.name, "oracle": oracle, "solver": solver, "order": order, "cells": cells,
                             "t_s": float(sol.t[-1]),
                             "L1_h": float(np.abs(h[-1] - h_ref).sum() * dx),
                             "L1_h_bernoulli": float(np.abs(h[-1] - h_bernoulli).sum() * dx),
                             "L1_hu": float(np.abs(hu[-1] - flow.q).sum() * dx),
                             "Linf_bernoulli_vs_swashes": vs_swashes, "cells_apart": cells_apart,
                             "dh_dt_end": float(np.abs(h[-1] - h[-2]).max() / (sol.t[-1] - sol.t[-2])),
                             "steps": sol.steps})
    df = pd.DataFrame(rows)
    keys = ("flow", "solver", "order")
    for error, name in (("L1_h", "order_h"), ("L1_h_bernoulli", "order_h_bernoulli"), ("L1_hu", "order_hu")):
        df[name] = observed_orders(df, keys, error=error)["observed_order"]
    return df


def steady_bump_section(errors: pd.DataFrame) -> str:
    """The verification report's section on the bump (markdown)."""
    cols = ["flow", "oracle", "solver", "order", "cells", "L1_h", "order_h", "L1_h_bernoulli", "order_h_bernoulli",
            "L1_hu", "order_hu", "Linf_bernoulli_vs_swashes", "cells_apart", "dh_dt_end"]
    return f"""## Steady flows over a bump (run to steady state)

SWASHES's 25 m channel with the bump max(0, 0.2 - 0.05 (x - 10)^2) m: subcritical
(q = 4.42 m^2/s, outflow depth 2 m), transcritical (q = 1.53 m^2/s, free outflow),
transcritical with a hydraulic jump (q = 0.18 m^2/s, outflow depth 0.33 m), all against
SWASHES, and supercritical (q = 25.0567 m^2/s, inflow depth 2 m), against the Bernoulli
solve of `steady_bump.exact_depth` (scipy) alone. `L1_h` is against the oracle, `L1_h_bernoulli`
against the Bernoulli solve (exact to round-off, where SWASHES's 7 printed digits limit
`L1_h` to about 1e-6 m^2), both in m^2; `L1_hu` is the discharge's distance from q in m^3/s;
observed orders between successive resolutions. `Linf_bernoulli_vs_swashes` (m) and
`cells_apart` (cells more than 1e-5 m apart) compare the Bernoulli solve with SWASHES:
SWASHES places the jump up to one cell downstream of the exact x_s = 11.6656 m.
`dh_dt_end` (m/s) is the largest rate of change of h over the last tenth of the run.

{md_table(errors[cols])}
"""
