"""How often the granular DOT Osher solver leaves its eigen-decomposition, counted outside the
hot kernels on the interface pairs of solved runs.

    counts = osher_fallbacks()            # DataFrame: one row per run, and a total row

For every interface of every snapshot (cell averages, wall interfaces against their mirrored
ghost included) it evaluates the two decisions ``continuum.core.riemann._osher`` takes:

- momentum reversal (ql3 qr3 < 0): the interface gets Rusanov's dissipation (splitting the
  path at the momentum's zero instead was tried: the depth recovery's cusp h ~ |Q3|^(2/3)
  there made the time step collapse in 4 stress states, d/h = 1e-3, Fr = 2, against walls);
- the test of ``granular_waves.eigensystem`` at each Gauss-Legendre point of the path: a
  point that fails it (complex or coinciding eigenvalues, cond(R) > COND_MAX) gets rho I
  instead of R |Lambda| R^-1.

Runs: the stress matrix's states (``granular.stress_case`` with the Osher solver) and the
thesis cases (cases/granular_*.toml) solved with the Osher solver. The counts are of
order-1 interface pairs on one geometry per interface (the left cell's); a second-order run's
reconstructed face values and the hydrostatic states at a geometry step are not counted.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd

from continuum.cases.case import Case
from continuum.core.riemann import _GL_S
from continuum.core.solver import State, solve
from continuum.errors import CaseError, NumericalFailure
from continuum.models.geometry import with_geometry
from continuum.models.granular_waves import COND_MAX, eigensystem
from continuum.verification.tables import md_table

COUNTS = ("interfaces", "gauss_points", "momentum_reversal", "complex_points", "ill_conditioned_points", "fallback_interfaces")
CASES_DIR = Path(__file__).resolve().parents[2] / "cases"


def path_fallbacks(ql, qr, p: tuple) -> tuple[bool, int, int]:
    """(momentum reversal: the interface gets Rusanov, Gauss-Legendre points of the path that get
    rho I because A has complex or coinciding eigenvalues, points that get it because
    cond(R) > COND_MAX) for one interface.

    A point whose three eigenvalues are all zero (a creeping layer clamped at the resting
    depth: A is nilpotent) is not counted: there rho I = 0 and R |Lambda| R^-1 = 0 agree."""
    ql = np.asarray(ql, dtype=np.float64)
    qr = np.asarray(qr, dtype=np.float64)
    if ql[2] * qr[2] < 0.0:
        return True, 0, 0
    dq = qr - ql
    complex_ = ill = 0
    for s in _GL_S:
        qs = ql + s * dq
        ok, lam, v, w, det, cond = eigensystem((float(qs[0]), float(qs[1]), float(qs[2])), p)
        if ok or max(abs(lam[0]), abs(lam[2])) == 0.0:
            continue
        if np.isfinite(cond):
            ill += 1
        else:
            complex_ += 1
    return False, complex_, ill


def interface_fallbacks(q: np.ndarray, p: tuple, geometry: np.ndarray, walls=(True, True)) -> dict:
    """Counts over the interfaces between the rows of q (N, 3), walls at the ends if asked."""
    pairs = [(q[i], q[i + 1], geometry[i]) for i in range(len(q) - 1)]
    if walls[0]:
        pairs.insert(0, (q[0] * (1.0, 1.0, -1.0), q[0], geometry[0]))
    if walls[1]:
        pairs.append((q[-1], q[-1] * (1.0, 1.0, -1.0), geometry[-1]))
    out = dict.fromkeys(COUNTS, 0)
    out["interfaces"] = len(pairs)
    for ql, qr, geo in pairs:
        rev, complex_, ill = path_fallbacks(ql, qr, with_geometry(p, geo[0], geo[1]))
        out["momentum_reversal"] += rev
        out["complex_points"] += complex_
        out["ill_conditioned_points"] += ill
        out["gauss_points"] += 0 if rev else 3
        out["fallback_interfaces"] += rev or complex_ + ill > 0
    return out


def run_fallbacks(case: Case) -> dict:
    """Solve the case and count on every snapshot (the initial state included)."""
    sol = solve(case)
    state = State(case)
    ng = state.geometry.shape[0] - case.grid.cells
    geometry = state.geometry[ng // 2: ng // 2 + case.grid.cells]
    walls = (case.left.kind == "wall", case.right.kind == "wall")
    total = dict.fromkeys(COUNTS, 0)
    for k in range(len(sol.t)):
        prim = {name: sol.fields[name][k] for name in ("h", "U", "z_b", "C")}
        q = case.spec.to_conserved(prim, state.p)
        for key, n in interface_fallbacks(q, state.kernel_p, geometry, walls).items():
            total[key] += n
    return total


def _thesis_case(path: Path, cells: int | None, snapshots: int) -> Case:
    import tomllib
    data = tomllib.loads(path.read_text())
    data.setdefault("name", path.stem)
    data.setdefault("numerics", {})["solver"] = "osher"
    data["numerics"]["order"] = 1
    data.setdefault("run", {})["snapshots"] = snapshots
    if cells is not None:
        data["grid"]["cells"] = min(cells, data["grid"]["cells"])
    return Case.from_dict(data)


def osher_fallbacks(quick: bool = True, progress=None) -> pd.DataFrame:
    """One row per run (stress states, thesis cases) and a total row; fractions of interface
    evaluations (reversal: of interfaces; conditioning: of Gauss-Legendre points)."""
    rows = []
    from continuum.verification.granular import stress_case
    grid = (((1e-3, 0.1), (0.5, 10.0), (20.0,), (40.0,)) if quick
            else ((1e-4, 1e-3, 0.01, 0.1), (0.5, 2.0, 10.0), (0.0, 20.0, 45.0), (10.0, 40.0)))
    for r, fr, slope, phi in itertools.product(*grid):
        name = f"stress d/h={r:g} Fr={fr:g} slope={slope:g} phi={phi:g}"
        try:
            case = stress_case(r, fr, slope, phi, solver="osher", order=1)
            rows.append({"run": name, **run_fallbacks(case)})
        except (CaseError, NumericalFailure) as exc:
            rows.append({"run": name, "note": str(exc)[:80]})
    for path in sorted(CASES_DIR.glob("granular_*.toml")):
        if progress:
            progress(f"verify: Osher fallbacks on {path.name}")
        try:
            case = _thesis_case(path, 100 if quick else None, 5 if quick else 20)
            rows.append({"run": path.stem, **run_fallbacks(case)})
        except (CaseError, NumericalFailure) as exc:
            rows.append({"run": path.stem, "note": str(exc)[:80]})
    df = pd.DataFrame(rows)
    num = list(COUNTS)
    df[num] = df[num].fillna(0).astype(int)
    stress = df.run.str.startswith("stress")
    totals = [{"run": name, **{k: int(df.loc[sel, k].sum()) for k in num}}
              for name, sel in (("total, stress states", stress), ("total, thesis cases", ~stress),
                                ("total", slice(None)))]
    df = pd.concat([df, pd.DataFrame(totals)], ignore_index=True)
    n = df.interfaces.clip(lower=1)
    df["reversal_fraction"] = df.momentum_reversal / n
    g = df.gauss_points.clip(lower=1)
    df["complex_fraction"] = df.complex_points / g
    df["ill_conditioned_fraction"] = df.ill_conditioned_points / g
    df["any_fallback_fraction"] = df.fallback_interfaces / n
    return df


def osher_section(df: pd.DataFrame) -> str:
    lines = ["## Granular DOT Osher: fallbacks", "",
             "Interfaces of solved Osher runs (order 1, every snapshot, wall interfaces included). "
             "Fallbacks: Rusanov where the momentum changes sign; rho I where A has complex or "
             f"coinciding eigenvalues, or where cond(R) > {COND_MAX:g} (Frobenius).", ""]
    for _, t in df[df.run.str.startswith("total")].iterrows():
        lines.append(f"- {t.run}: {int(t.interfaces)} interfaces; reversal {100 * t.reversal_fraction:.3g} %, "
                     f"complex {100 * t.complex_fraction:.3g} % and ill-conditioned "
                     f"{100 * t.ill_conditioned_fraction:.3g} % of the Gauss points; a fallback at "
                     f"{100 * t.any_fallback_fraction:.3g} % of the interfaces")
    return "\n".join(lines) + "\n\n" + md_table(df) + "\n"
