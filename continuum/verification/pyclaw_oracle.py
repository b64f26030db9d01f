"""LeVeque's (1998) perturbation over a bump computed by PyClaw (Clawpack), an independent program.

    x, eta = leveque_reference(cells=6400)    # needs clawpack (available() says whether)

PyClaw's classic solver with its f-wave Riemann solver for shallow water over bathymetry
(``riemann.shallow_bathymetry_fwave_1D``, well-balanced: LeVeque's own method for this
problem), second order with the MC limiter, CFL 0.9, extrapolation at both ends; the same
bump, hump and g as ``continuum.cases.initial.sw_leveque`` (set up here from the problem's
definition, not from our code). clawpack builds from source with gfortran (Debian package
``gfortran``): ``pip install clawpack==5.14.0``; ``make bench`` does this when gfortran exists.
Without it the comparison is skipped and the report says so.
"""
from __future__ import annotations

import numpy as np

G = 9.81
INSTALL_HINT = "clawpack is not installed (apt-get install gfortran; pip install clawpack==5.14.0)"


def available() -> bool:
    try:
        from clawpack import pyclaw, riemann  # noqa: F401
    except ImportError:
        return False
    return True


def leveque_reference(cells: int, epsilon: float = 0.2, t_end: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres (m) and free surface eta (m) at t_end on [0, 2] m, computed by PyClaw."""
    if not available():
        raise RuntimeError(INSTALL_HINT)
    from clawpack import pyclaw, riemann

    solver = pyclaw.ClawSolver1D(riemann.shallow_bathymetry_fwave_1D)
    solver.kernel_language = "Fortran"
    solver.fwave = True
    solver.order = 2
    solver.limiters = pyclaw.limiters.tvd.MC
    for bc in (solver.bc_lower, solver.bc_upper, solver.aux_bc_lower, solver.aux_bc_upper):
        bc[0] = pyclaw.BC.extrap
    solver.cfl_desired = 0.9
    solver.cfl_max = 1.0
    domain = pyclaw.Domain(pyclaw.Dimension(0.0, 2.0, cells, name="x"))
    state = pyclaw.State(domain, 2, 1)
    x = state.grid.x.centers
    bed = np.where(np.abs(x - 1.5) <= 0.1, 0.25 * (np.cos(10.0 * np.pi * (x - 1.5)) + 1.0), 0.0)
    state.aux[0, :] = bed
    state.q[0, :] = np.where((x >= 1.1) & (x <= 1.2), 1.0 + epsilon, 1.0) - bed
    state.q[1, :] = 0.0
    state.problem_data.update({"grav": G, "dry_tolerance": 1e-3, "sea_level": 0.0})
    claw = pyclaw.Controller()
    claw.solution = pyclaw.Solution(state, domain)
    claw.solver = solver
    claw.tfinal = t_end
    claw.num_output_times = 1
    claw.output_format = None     # nothing written to disk
    claw.keep_copy = True
    claw.verbosity = 0
    claw.run()
    final = claw.frames[-1]
    if abs(final.t - t_end) > 1e-12:
        raise RuntimeError(f"PyClaw stopped at t = {final.t} s instead of {t_end} s")
    return np.array(x), np.array(final.q[0] + bed)
