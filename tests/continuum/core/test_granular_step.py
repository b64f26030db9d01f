"""The granular step (continuum.core.granular_step) against the generic step and Python time
loop (``solve(case, fused=False)``, an independent arrangement of the same scheme that recovers
every state where it needs it): with the cubic's eigenvalue bounds (``cubic_bounds``: also the
power for the closure depth and the recovered half-step state for the second-order friction)
the same solution to the bit, the same steps and retries, on the cases where the granular step
does something of its own (rigid-base steps, a contraction, the erosion law's evolving static
bed, an inclined plane, a failing pile, walls and inflow ghosts, float32). What ``solve`` runs
changes the arithmetic in three places, each checked here against that to a stated tolerance:
Newton bounds a few 1e-6 of the spread outside the cubic's roots, closure depths by Halley's
iteration from the cell's previous depth (within 2 ulp of the exact root, the power within 12),
and at second order the layer at t + dt/2 from the mean of the predicted faces' rows instead of
the recovery of their mean state (O(dx^2) apart where the flow is smooth). The model kernels
are checked against independent answers in tests/continuum/models/test_granular_cells.py."""
import tomllib
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.verification import granular as vg

CASES = Path(__file__).resolve().parents[3] / "cases"


def _from_file(name, t_end, cells=None, **numerics):
    data = tomllib.loads((CASES / name).read_text())
    data["run"].update(t_end=t_end, snapshots=2)
    if cells:
        data["grid"]["cells"] = cells
    data["numerics"].update(numerics)
    return Case.from_dict(data)


def _assert_same(a, b):
    assert a.steps == b.steps and a.rejected_steps == b.rejected_steps
    for name in a.fields:
        np.testing.assert_array_equal(a.fields[name], b.fields[name], err_msg=name)
    assert a.removed_volume == b.removed_volume


@pytest.mark.parametrize("solver", list(SOLVERS))
@pytest.mark.parametrize("order", [1, 2])
def test_dam_break_and_uniform_flow_bit_identical_to_the_generic_step(solver, order):
    for case in (vg.dam_break_case(120, solver, order, 0.05), vg.uniform_case(80, solver, order, 0.05)):
        _assert_same(solve(case, fused=False), solve(case, cubic_bounds=True))


@pytest.mark.parametrize("name, t_end", [
    ("granular_dam_break_stepped_base.toml", 0.1),      # rigid-base steps: the generic interface
    ("granular_dam_break_contraction.toml", 0.1),       # width steps
    ("granular_dam_break_erodible.toml", 0.1),          # the evolving static bed (4-column geometry)
    ("granular_inclined_dam_break.toml", 0.1),          # gravity along the plane
    ("granular_pile_above_friction.toml", 0.1),         # static friction, a failing pile
    ("granular_uniform_periodic_inflow.toml", 0.05),    # inflow ghosts from the boundary law
])
@pytest.mark.parametrize("order", [1, 2])
def test_case_files_bit_identical_to_the_generic_step(name, t_end, order):
    case = _from_file(name, t_end, cells=120, order=order)
    _assert_same(solve(case, fused=False), solve(case, cubic_bounds=True))


def test_float32_bit_identical_to_the_generic_step():
    case = _from_file("granular_dam_break.toml", 0.1, cells=120, precision="float32", solver="hllem", order=2)
    _assert_same(solve(case, fused=False), solve(case, cubic_bounds=True))


@pytest.mark.parametrize("solver", list(SOLVERS))
@pytest.mark.parametrize("order", [1, 2])
def test_sanity_the_fast_arithmetic_changes_the_dam_break_by_less_than_1e_5_m(solver, order):
    # the Newton bounds lie about 1e-6 of the eigenvalues' spread outside the cubic's roots and
    # the dissipation follows them; the depths by Halley's iteration differ from the power's by
    # a few ulp; at second order the friction's half-step layer is the faces' mean: the front of
    # the collapsing column (0.2 m step) moves by a few micrometres (measured 0.7 to 2.3e-6 m)
    case = vg.dam_break_case(200, solver, order, 0.1)
    a = solve(case, cubic_bounds=True)
    b = solve(case)
    assert abs(a.steps - b.steps) <= 1
    np.testing.assert_allclose(b.final("eta"), a.final("eta"), rtol=0, atol=1e-5)


@pytest.mark.parametrize("name, order, atol", [
    ("granular_dam_break_stepped_base.toml", 2, 1e-5),    # measured 1.7e-6 m
    ("granular_dam_break_erodible.toml", 2, 1e-5),        # 2e-16 m
    ("granular_inclined_dam_break.toml", 2, 1e-5),        # 6e-8 m
    # the failing pile's front: a cell on the point of starting is weighed against the faces' mean
    # layer (backward Euler where their regimes differ) instead of their mean state's; it starts
    # a step later, and the surface near the front differs by 5.7e-5 m of the 0.1 m pile at 0.1 s
    ("granular_pile_above_friction.toml", 2, 2e-4),
])
def test_sanity_the_fast_arithmetic_on_the_case_files(name, order, atol):
    case = _from_file(name, 0.1, cells=120, order=order)
    a = solve(case, cubic_bounds=True)
    b = solve(case)
    assert abs(a.steps - b.steps) <= 1
    np.testing.assert_allclose(b.final("eta"), a.final("eta"), rtol=0, atol=atol)
