"""The whole verification run: the shallow-water suite against exact answers, then the
granular model's stress matrix and self-convergence. ``granflow continuum verify``."""
from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from continuum.verification.granular import self_convergence, stress_matrix
from continuum.verification.granular_friction import independent_checks
from continuum.verification.shallow_water import (
    bed_step_agreement,
    lake_at_rest,
    leveque_errors,
    riemann_errors,
    smooth_convergence,
)


@dataclass(frozen=True)
class VerificationResults:
    riemann: pd.DataFrame
    leveque: pd.DataFrame
    lake: pd.DataFrame
    convergence: pd.DataFrame
    bed_step: pd.DataFrame
    granular_stress: pd.DataFrame | None = None
    granular_convergence: pd.DataFrame | None = None
    granular_independent: dict | None = None   # name -> DataFrame (granular_friction.independent_checks)


def run_verification(quick: bool = False, progress=print) -> VerificationResults:
    cells = (100, 200, 400) if quick else (100, 200, 400, 800, 1600, 3200)
    progress(f"verify: exact Riemann problems at {cells} cells")
    riemann = riemann_errors(cells)
    progress("verify: LeVeque perturbation over a bump")
    leveque = leveque_errors(cells=200 if quick else 400, reference_cells=3200 if quick else 6400)
    progress("verify: lake at rest in float32 and float64")
    lake = lake_at_rest(cells=200 if quick else 400)
    progress("verify: convergence order on a smooth simple wave")
    conv = smooth_convergence((50, 100, 200, 400) if quick else (50, 100, 200, 400, 800, 1600))
    progress("verify: solvers against each other on a dam break over a bed step")
    bed = bed_step_agreement((200, 800) if quick else (400, 1600), reference_cells=3200 if quick else 6400)
    progress("verify: granular model, stress matrix of extreme states")
    stress = (stress_matrix(d_over_h=(1e-4, 1e-2, 0.1), froude=(0.0, 10.0), slopes=(0.0, 45.0), phis=(10.0, 40.0),
                            orders=(1,)) if quick else stress_matrix())
    progress("verify: granular model, self-convergence of the dam break and the perturbed uniform flow")
    gconv = self_convergence(cells=(100, 200, 400) if quick else (100, 200, 400, 800, 1600),
                             reference_cells=1600 if quick else 3200)
    independent = independent_checks(quick, progress)
    return VerificationResults(riemann, leveque, lake, conv, bed, stress, gconv, independent)
