"""The rigid base as geometry, z_rigid(x): a piecewise-linear table (sloped, stepped) in the case.

Outside answers: material at rest below its friction angle stays exactly at rest whatever
lies under it (the base is not reached by any flow); a raised part of the base that the
material does not reach cannot change the result; one that it reaches does.
"""
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.errors import CaseError

ROOT = Path(__file__).resolve().parents[3]
T5 = math.tan(math.radians(5.0))

# under the 0.1 m pile of cases/granular_pile_below_friction.toml (bed z_b = 0, surface 0 off
# the pile): a 0.3 m step up to 0.5 mm below the surface on the right (thinner than the resting
# layer, 0.75 mm), and a sloped staircase
STEPPED = [[-1.0, -0.3], [0.05, -0.3], [0.05, -0.0005], [1.0, -0.0005]]
SLOPED = [[-1.0, -0.2], [-0.3, -0.05], [-0.3, -0.02], [0.3, -0.002], [0.3, -0.001], [1.0, -0.001]]


def rest_case(solver, order, base, slope_angle=0.0, cells=100):
    d = tomllib.loads((ROOT / "cases" / "granular_pile_below_friction.toml").read_text())
    d["grid"]["cells"] = cells
    d["initial"]["slope_angle"] = slope_angle
    d["numerics"].update(solver=solver, order=order)
    d["run"].update(t_end=2.0, snapshots=4)
    del d["parameters"]["rigid_base"]
    d["geometry"] = {"rigid_base": base}
    return Case.from_dict(d)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("order", (1, 2))
@pytest.mark.parametrize("base, slope_angle", [(STEPPED, 0.0), (SLOPED, 0.0),
                                               ([[-1.0, T5 - 0.02], [1.0, -T5 - 0.02]], 5.0)],
                         ids=["stepped", "sloped staircase", "sloped under a sloping bed"])
def test_rest_over_a_stepped_or_sloped_rigid_base_stays_exactly(solver, order, base, slope_angle):
    sol = solve(rest_case(solver, order, base, slope_angle))
    assert np.abs(sol.fields["U"]).max() == 0.0
    eta = sol.fields["eta"]
    assert np.abs(eta - eta[0]).max() <= 1e-14
    assert sol.conservation_error["Q1"] < 1e-13


def thesis_dam_break(base, solver="hllem", order=1, cells=150, t_end=0.6):
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break.toml").read_text())
    d["grid"]["cells"] = cells
    d["numerics"].update(solver=solver, order=order)
    d["run"].update(t_end=t_end, snapshots=12)
    del d["parameters"]["rigid_base"]
    d["geometry"] = {"rigid_base": base}
    return Case.from_dict(d)


@pytest.mark.parametrize("solver, order", [("hllem", 1), ("osher", 2)])
def test_a_raised_base_the_material_does_not_reach_changes_nothing(solver, order):
    flat = solve(thesis_dam_break(0.0, solver, order))
    # 0.99 m: 1 cm under the right reservoir's surface, from x = 1 m (the flow stops short of it)
    raised = solve(thesis_dam_break([[-1.5, 0.0], [1.0, 0.0], [1.0, 0.99], [1.5, 0.99]], solver, order))
    moving = (np.abs(flat.fields["U"]) > 0).any(axis=0)
    assert flat.x[moving].max() < 1.0 - 0.1                   # the flow does not reach the raised part
    for name in ("h", "U", "z_b", "C", "eta"):
        np.testing.assert_array_equal(raised.fields[name], flat.fields[name])


def test_a_raised_base_under_the_collapse_changes_it():
    flat = solve(thesis_dam_break(0.0))
    # the base 0.1 m under the left reservoir's surface: the collapse there is 0.1 m deep at most
    raised = solve(thesis_dam_break([[-1.5, 1.1], [0.0, 1.1], [0.0, 0.0], [1.5, 0.0]]))
    u_flat = np.abs(flat.fields["U"]).max()
    u_raised = np.abs(raised.fields["U"]).max()
    assert abs(u_raised - u_flat) > 0.1 * u_flat


def test_sanity_the_constant_shorthand_is_the_constant_table():
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break.toml").read_text())
    d["grid"]["cells"] = 60
    d["run"].update(t_end=0.2, snapshots=12)
    a = solve(Case.from_dict(d))
    b = solve(thesis_dam_break([[-1.5, 0.0], [1.5, 0.0]], cells=60, t_end=0.2))
    for name in ("U", "eta", "C"):
        np.testing.assert_array_equal(a.final(name), b.final(name))


@pytest.mark.parametrize("base, words", [
    ([[-1.5, 0.0], [0.5, 0.0], [0.2, 0.1], [1.5, 0.1]], ["geometry.rigid_base[2]", "0.2", "non-decreasing"]),
    ([[-1.0, 0.0], [1.5, 0.0]], ["geometry.rigid_base", "-1.0", "[-1.5, 1.5]"]),
    ([[-1.5, 0.0], [0.0, 0.0], [0.0, 0.1], [0.0, 0.2], [1.5, 0.2]], ["three points", "0.0"]),
    ([[-1.5, 0.0], [1.5]], ["geometry.rigid_base[1]", "pair"]),
    ("flat", ["geometry.rigid_base", "'flat'"]),
    ([[-1.5, 0.0], [0.0, 0.0], [0.0, 1.1], [1.5, 1.1]], ["free surface", "1.0", "x = 0.01 m"]),
])
def test_bad_rigid_base_tables_are_refused_in_one_line(base, words):
    with pytest.raises(CaseError) as err:
        thesis_dam_break(base)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_table_and_number_together_are_refused():
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break.toml").read_text())
    d["geometry"] = {"rigid_base": 0.0}
    with pytest.raises(CaseError, match="geometry.rigid_base and parameters.rigid_base"):
        Case.from_dict(d)
