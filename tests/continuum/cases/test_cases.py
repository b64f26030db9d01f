"""Bad input: one-line errors that name the key, the value and what is allowed."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.errors import CaseError, NumericalFailure
from continuum.core.solver import solve


def base(**over):
    data = {
        "model": "shallow_water",
        "grid": {"x_min": -1.0, "x_max": 1.0, "cells": 50},
        "initial": {"kind": "riemann", "left": {"h": 1.0}, "right": {"h": 0.5}},
        "numerics": {"solver": "hllem", "order": 2, "cfl": 0.9},
        "run": {"t_end": 0.05, "snapshots": 1},
    }
    for key, value in over.items():
        section, _, name = key.partition("__")
        if name:
            data.setdefault(section, {})[name] = value
        else:
            data[section] = value
    return data


@pytest.mark.parametrize("over,words", [
    ({"model": "navier_stokes"}, ["model", "navier_stokes", "shallow_water"]),
    ({"numerics__solver": "roe"}, ["numerics.solver", "roe", "hllem"]),
    ({"numerics__cfl": 1.5}, ["numerics.cfl", "1.5", "(0, 1]"]),
    ({"numerics__cfl": 0.0}, ["numerics.cfl", "0.0"]),
    ({"numerics__order": 3}, ["numerics.order", "3"]),
    ({"numerics__solvr": "hllem"}, ["numerics.solvr", "did you mean 'solver'"]),
    ({"grid__cels": 10}, ["grid.cels", "cells"]),
    ({"initial": {"kind": "riemann", "left": {"h": -1.0}, "right": {"h": 1.0}}}, ["h", "negative", ">= 0"]),
    ({"initial": {"kind": "tsunami"}}, ["initial.kind", "tsunami", "riemann"]),
    ({"boundary__left": "open"}, ["boundary.left", "open", "transmissive"]),
    ({"boundary__left": "periodic"}, ["periodic", "both"]),
    ({"run__t_end": -1.0}, ["run.t_end", "-1.0"]),
    ({"parameters__gravity": 9.81}, ["parameters.gravity", "g"]),
])
def test_bad_case_raises_a_one_line_error(over, words):
    with pytest.raises(CaseError) as info:
        Case.from_dict(base(**over))
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_missing_grid_key_is_named():
    data = base()
    del data["grid"]["cells"]
    with pytest.raises(CaseError, match="grid.cells is missing"):
        Case.from_dict(data)


def test_cli_reports_bad_input_in_one_line_and_exits_non_zero(tmp_path: Path):
    case = tmp_path / "bad.toml"
    case.write_text('model = "shallow_water"\n[grid]\nx_min = 0.0\nx_max = 1.0\ncells = 10\n'
                    '[initial]\nkind = "riemann"\nleft = { h = 1.0 }\nright = { h = 1.0 }\n'
                    '[numerics]\ncfl = 2.0\n')
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "workflows.cli", "continuum", "run", str(case), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "granflow: error: numerics.cfl = 2.0 is outside the allowed range (0, 1]"]
    assert not out.exists()


def test_cli_runs_a_case_and_writes_solution(tmp_path: Path):
    root = Path(__file__).resolve().parents[3]
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "workflows.cli", "continuum", "run",
                           str(root / "cases" / "dam_break_dry.toml"), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    from continuum.cases.solution import Solution
    sol = Solution.read(out / "solution.h5")
    assert sol.fields["h"].shape == (11, 400)
    assert sol.conservation_error["h"] < 1e-12
    assert (out / "evolution.png").stat().st_size > 0
    assert not list(out.glob("*.tmp*"))


def test_non_finite_state_raises_with_time_cell_and_state():
    # A depth so large that the momentum flux g h^2 / 2 overflows to inf in the first step.
    with pytest.raises(NumericalFailure) as info:
        solve(Case.from_dict(base(initial={"kind": "riemann", "left": {"h": 1e200}, "right": {"h": 1.0}})))
    message = str(info.value)
    assert "t = " in message and "cell" in message and "x = " in message


def _inflow_case(amplitude, snapshots=40, t_end=0.4):
    data = base(boundary={"left": {"kind": "inflow", "hu": {"mean": 0.5, "amplitude": amplitude, "period": 0.2}},
                          "right": "transmissive"},
                initial={"kind": "riemann", "left": {"h": 1.0, "u": 0.5}, "right": {"h": 1.0, "u": 0.5}})
    data["run"] = {"t_end": t_end, "snapshots": snapshots}
    return solve(Case.from_dict(data))


def test_steady_inflow_keeps_a_uniform_flow_uniform():
    sol = _inflow_case(0.0)
    np.testing.assert_allclose(sol.fields["h"], 1.0, atol=1e-14)
    np.testing.assert_allclose(sol.fields["u"], 0.5, atol=1e-14)


def test_periodic_inflow_drives_the_discharge_at_the_inlet():
    sol = _inflow_case(0.1)
    hu0 = sol.fields["h"][:, 0] * sol.fields["u"][:, 0]
    # the inlet cell follows the prescribed discharge: its mean and amplitude (a small
    # phase lag remains from the half cell between the boundary face and the centre)
    later = hu0[sol.t >= 0.2]
    assert abs(later.mean() - 0.5) < 0.01
    assert 0.5 * (later.max() - later.min()) == pytest.approx(0.1, rel=0.15)


def test_reflective_walls_conserve_mass_exactly():
    data = base(boundary={"left": "wall", "right": "wall"})
    data["run"] = {"t_end": 1.0, "snapshots": 2}
    sol = solve(Case.from_dict(data))
    mass = sol.fields["h"].sum(axis=1) * (2.0 / 50)
    np.testing.assert_allclose(mass, mass[0], rtol=1e-13)


def test_a_step_that_breaks_the_cfl_bound_is_rejected():
    # A dam break onto a dry bed starting from rest: the first dt is set by the
    # resting reservoir; the front then accelerates, so some steps must be retried.
    data = base(initial={"kind": "riemann", "left": {"h": 1.0}, "right": {"h": 0.0}},
                numerics={"solver": "osher", "order": 1, "cfl": 0.95, "cfl_max": 0.95})
    sol = solve(Case.from_dict(data))
    assert sol.rejected_steps > 0


def test_uniform_boundary_continues_the_initial_flow_for_the_closure_the_run_uses(tmp_path):
    """kind = "uniform": ghost states half a cell beyond each end are the closure's uniform flow on
    the friction slope (Q1 = C h + C* z_b, Q2 = h + z_b, Q3 = alpha C h U), for the case's closure
    and for a closure file given later (no hand-computed numbers)."""
    import math

    from continuum.models.closures import Closure

    root = Path(__file__).resolve().parents[3]
    case = Case.from_toml(root / "cases" / "granular_uniform_periodic_inflow.toml")
    Closure(phi=25.0, e1=0.05).write_json(tmp_path / "closure.json")
    for c, cl in ((case, Closure()), (case.with_closure(tmp_path / "closure.json"), Closure(phi=25.0, e1=0.05))):
        h, u, dx = 0.05, 0.5, c.grid.dx
        conc = float(cl.concentration(np.array([h]), np.array([u]))[0])
        for side, x in (("left", -0.5 * dx), ("right", 2.0 + 0.5 * dx)):
            zb = -math.sin(math.radians(cl.phi)) * x
            bc = getattr(c, side)
            assert bc.code == 4 and bc.prescribed["Q1"].mean == pytest.approx(conc * h + cl.c_star * zb, rel=1e-12)
            assert bc.prescribed["Q2"].mean == pytest.approx(h + zb, rel=1e-12)
            assert bc.prescribed["Q3"].mean == pytest.approx(float(cl.alpha(conc)) * conc * h * u, rel=1e-12)
        assert c.left.prescribed["Q3"].amplitude == 2e-3 and c.left.prescribed["Q3"].period == 0.1
        assert c.right.prescribed["Q3"].amplitude == 0.0


def test_uniform_boundary_is_refused_for_shallow_water_and_bad_discharge():
    base = {"model": "shallow_water", "grid": {"x_min": 0.0, "x_max": 1.0, "cells": 10},
            "initial": {"kind": "riemann", "left": {"h": 1.0, "u": 0.0, "b": 0.0},
                        "right": {"h": 1.0, "u": 0.0, "b": 0.0}},
            "boundary": {"left": {"kind": "uniform"}}}
    with pytest.raises(CaseError, match="only for the granular model"):
        Case.from_dict(base)
    gr = {"model": "granular", "grid": {"x_min": 0.0, "x_max": 1.0, "cells": 10},
          "initial": {"kind": "uniform"}, "boundary": {"left": {"kind": "uniform", "discharge": {"period": -1}}}}
    with pytest.raises(CaseError, match="boundary.left.discharge.period"):
        Case.from_dict(gr)
    gr["boundary"]["left"] = {"kind": "uniform", "Q1": 0.1}
    with pytest.raises(CaseError, match="boundary.left.Q1"):
        Case.from_dict(gr)


def _uniform_channel(length, cells, characteristic=True):
    import dataclasses

    c = Case.from_dict({
        "model": "granular", "grid": {"x_min": 0.0, "x_max": length, "cells": cells},
        "initial": {"kind": "uniform", "h": 0.05, "U": 0.5, "z_b0": 0.0, "x_ref": 0.0},
        "numerics": {"solver": "hllem", "order": 2, "cfl": 0.9},
        "boundary": {"left": {"kind": "uniform", "discharge": {"amplitude": 5e-4, "period": 0.2}},
                     "right": {"kind": "uniform"}},
        "run": {"t_end": 1.5, "snapshots": 1}})
    if not characteristic:
        c = dataclasses.replace(c, **{side: dataclasses.replace(getattr(c, side), outgoing=None, uniform=False)
                                      for side in ("left", "right")})
    return c


def test_uniform_boundary_lets_the_outgoing_waves_leave():
    """Transparency: the 2 m channel fed with a small periodic discharge against the first 2 m of a
    4 m channel at t = 1.5 s (before anything comes back from its end). With the characteristic
    treatment (outgoing waves from the interior) the truncation error is 0.8 % of the
    perturbation (measured 1.62e-4 m/s of 0.019, default closure with alpha(C); 1.25e-4 of 0.024
    with the constant alpha_cu = 0.663); imposing all three ghost components instead reflects 7.3
    times more (measured 1.18e-3 m/s; 24 times with the constant alpha)."""
    long = solve(_uniform_channel(4.0, 400))
    ref = long.final("U")[:200]
    amplitude = np.abs(ref - 0.5).max()
    err = np.abs(solve(_uniform_channel(2.0, 200)).final("U") - ref).max()
    imposed = np.abs(solve(_uniform_channel(2.0, 200, characteristic=False)).final("U") - ref).max()
    assert err < 1e-2 * amplitude
    assert imposed > 5 * err


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[3] / "cases").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_sanity_every_shipped_case_loads_with_its_geometry(path):
    case = Case.from_toml(path)
    geometry = case.cell_geometry(2)
    assert geometry.shape == (case.grid.cells + 4, 2) and (geometry[:, 0] > 0).all()
