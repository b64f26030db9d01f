"""Closure values, closure.json, and bad granular input: one-line errors before any run."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.models.closures import DEFAULTS, UNITS, Closure
from continuum.errors import CaseError

ROOT = Path(__file__).resolve().parents[3]


def closure_file(tmp_path, values=None, units=None, drop=None):
    data = {"format": "granflow.closure/1", "relation": "C = C* E1 / (E1 + alpha_cu Fr d / h)",
            "values": dict(DEFAULTS if values is None else values), "units": dict(UNITS if units is None else units),
            "fit_quality": {"r2": 0.9}, "runs": ["abc123"]}
    if drop:
        del data["values"][drop]
    path = tmp_path / "closure.json"
    path.write_text(json.dumps(data))
    return path


def granular_case(**over):
    data = {"model": "granular", "grid": {"x_min": -0.5, "x_max": 0.5, "cells": 40},
            "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
            "boundary": {"left": "wall", "right": "wall"}, "run": {"t_end": 0.01, "snapshots": 1}}
    data.update(over)
    return data


def test_defaults_are_the_documented_thesis_values():
    c = Closure()
    assert (c.c_star, c.e1, c.alpha_cu, c.d, c.rho_s) == (0.61, 0.025, 0.663, 7.5e-4, 1035.0)
    assert 16.0 <= c.phi <= 26.0


def test_closure_json_round_trip(tmp_path):
    c = Closure(phi=24.0, e1=0.03)
    path = c.write_json(tmp_path / "c.json")
    back = Closure.from_json(path)
    assert back.values() == c.values()


def test_concentration_relation_is_the_dilatancy_closure():
    h, u = np.array([0.05, 0.1]), np.array([0.5, 2.0])
    constant = Closure(alpha_law=None)
    fr = u / np.sqrt(constant.g * h)
    expected = constant.c_star * constant.e1 / (constant.e1 + constant.alpha_cu * fr * constant.d / h)
    np.testing.assert_allclose(constant.concentration(h, u), expected, rtol=1e-14)
    c = Closure()                  # the default law alpha(C): C solves the same relation with alpha(C)
    conc = c.concentration(h, u)
    np.testing.assert_allclose(conc, c.c_star * c.e1 / (c.e1 + c.alpha(conc) * fr * c.d / h), rtol=1e-13)
    assert c.concentration(np.array([0.1]), np.array([0.0]))[0] == c.c_star


@pytest.mark.parametrize("key,value,words", [
    ("c_star", 0.8, ["closure.c_star", "0.8", "(0, 0.74]"]),
    ("c_star", 0.0, ["closure.c_star", "(0, 0.74]"]),
    ("e1", 0.0, ["closure.e1", "> 0"]),
    ("e1", -1.0, ["closure.e1", "> 0"]),
    ("phi", 75.0, ["closure.phi", "deg"]),
    ("d", -1e-3, ["closure.d", "m"]),
])
def test_bad_closure_value_is_one_line(key, value, words):
    with pytest.raises(CaseError) as info:
        Closure(**{key: value})
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_closure_file_missing_a_field(tmp_path):
    with pytest.raises(CaseError, match=r"closure.values.e1 is missing"):
        Closure.from_json(closure_file(tmp_path, drop="e1"))


def test_closure_file_with_wrong_units(tmp_path):
    units = dict(UNITS, phi="rad")
    with pytest.raises(CaseError, match=r"closure.units.phi = 'rad' is not the expected unit 'deg'"):
        Closure.from_json(closure_file(tmp_path, units=units))


def test_closure_file_that_is_not_json(tmp_path):
    path = tmp_path / "closure.json"
    path.write_text("{not json")
    with pytest.raises(CaseError, match="not valid JSON"):
        Closure.from_json(path)


def test_inline_closure_table_and_unknown_key():
    case = Case.from_dict(granular_case(closure={"phi": 30.0}))
    assert case.closure.phi == 30.0 and case.parameter_values["phi"] == 30.0
    with pytest.raises(CaseError, match=r"closure.phii is not a known closure value \(did you mean 'phi'\?\)"):
        Case.from_dict(granular_case(closure={"phii": 30.0}))


@pytest.mark.parametrize("initial,words", [
    ({"kind": "riemann", "left": {"h": 0.05, "U": 0.5, "C": 0.7}, "right": {"h": 0.05, "U": 0.5}},
     ["initial.C", "0.7", "[0, C*]"]),
    ({"kind": "riemann", "left": {"h": -0.05, "U": 0.5}, "right": {"h": 0.05, "U": 0.5}},
     ["initial.h", "-0.05", "h >= 0"]),
    ({"kind": "riemann", "left": {"h": 0.05, "U": 0.5, "Q": 1.0}, "right": {"h": 0.05}},
     ["initial.left.Q", "allowed"]),
    ({"kind": "avalanche"}, ["initial.kind", "avalanche", "dam_break"]),
])
def test_bad_granular_initial_state_is_one_line(initial, words):
    with pytest.raises(CaseError) as info:
        Case.from_dict(granular_case(initial=initial))
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_bad_rest_parameters():
    with pytest.raises(CaseError, match=r"parameters.rest_dilation = 1.5 is outside the allowed range \(0, 1\)"):
        Case.from_dict(granular_case(parameters={"rest_dilation": 1.5}))


def test_cli_closure_option_records_the_closure(tmp_path):
    path = closure_file(tmp_path, values=dict(DEFAULTS, phi=22.0))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "workflows.cli", "continuum", "run",
                           str(ROOT / "cases" / "granular_pile_below_friction.toml"), "--out", str(out),
                           "--closure", str(path), "--no-plots"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    from continuum.cases.solution import Solution
    sol = Solution.read(out / "solution.h5")
    case = json.loads(sol.case_json)
    assert case["closure"]["values"]["phi"] == 22.0
    # the file's closure, unchanged (the pile case pins nothing); a file without alpha_law: constant alpha
    assert case["closure"]["source"] == str(path) and "alpha_law" not in case["closure"]
    assert case["closure"]["values"]["alpha_cu"] == DEFAULTS["alpha_cu"]
    assert set(sol.fields) >= {"h", "U", "z_b", "C", "eta"}


def test_cli_bad_closure_file_is_one_line(tmp_path):
    path = closure_file(tmp_path, values=dict(DEFAULTS, c_star=0.9))
    proc = subprocess.run([sys.executable, "-m", "workflows.cli", "continuum", "run",
                           str(ROOT / "cases" / "granular_pile_below_friction.toml"), "--out", str(tmp_path / "o"),
                           "--closure", str(path)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "granflow: error: closure.c_star = 0.9 is outside the allowed range (0, 0.74]"]


def test_rigid_base_above_the_material_is_refused():
    case = {"model": "granular", "grid": {"x_min": -0.5, "x_max": 0.5, "cells": 10},
            "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
            "parameters": {"rigid_base": 1.1}}
    with pytest.raises(CaseError) as err:
        Case.from_dict(case).initial_primitive()
    msg = str(err.value)
    assert "\n" not in msg and "rigid_base" in msg and "1.0" in msg


def test_inline_closure_values_stay_pinned_over_a_closure_file(tmp_path):
    path = Closure(e1=0.3, alpha_cu=0.9, phi=24.0).write_json(tmp_path / "closure.json")
    case = Case.from_dict({"model": "granular", "grid": {"x_min": 0.0, "x_max": 1.0, "cells": 10},
                           "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
                           "closure": {"alpha_cu": 1.0}}).with_closure(path)
    cl = case.closure
    assert (cl.alpha_cu, cl.e1, cl.phi) == (1.0, 0.3, 24.0)   # pinned by the case; the rest from the file
    assert "alpha_cu = 1 (file: 0.9)" in cl.source
    with pytest.raises(CaseError, match="closure.alpha_cu = 2.0 is outside the allowed range"):
        Case.from_dict({"model": "granular", "grid": {"x_min": 0.0, "x_max": 1.0, "cells": 10},
                        "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
                        "closure": {"file": str(path), "alpha_cu": 2.0}}).closure
