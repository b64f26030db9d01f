"""A partial closure.json in the continuum run (real solver): a not-fitted value is refused unless
the case gives it inline, and a run outside the calibration's range says so once, with how far."""
from __future__ import annotations

import json
from pathlib import Path

from synthetic_campaign import synthetic_runs
from workflows.calibrate import calibrate_runs
from workflows.cli import main

ROOT = Path(__file__).resolve().parents[2]
DAM = ROOT / "cases" / "granular_dam_break.toml"


def _partial_closure(tmp_path):
    # one slope: phi cannot be fitted; everything else is
    cl = calibrate_runs(synthetic_runs(0, n=6, slopes=[30.0], widths=(8.0, 12.0, 16.0, 20.0)))
    assert list(cl["not_fitted"]) == ["phi"]
    path = tmp_path / "closure.json"
    path.write_text(json.dumps(cl))
    return path, cl


def _case(tmp_path, extra_closure=""):
    text = DAM.read_text()
    if extra_closure:   # the shipped case may have no [closure] table (it pins nothing)
        text = (text.replace("[closure]\n", "[closure]\n" + extra_closure) if "[closure]\n" in text
                else text.rstrip("\n") + "\n\n[closure]\n" + extra_closure)
    text = text.replace("t_end = 1.0", "t_end = 0.3").replace("cells = 300", "cells = 120")
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


def test_not_fitted_value_is_refused_without_an_inline_value(tmp_path, capsys):
    closure, _ = _partial_closure(tmp_path)
    code = main(["continuum", "run", str(_case(tmp_path)), "--closure", str(closure), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "closure.values.phi is not fitted" in err and "distinct value(s) of the slope" in err
    assert "give phi inline" in err and not (tmp_path / "o" / "solution.h5").exists()


def test_inline_value_stands_in_and_the_validity_excursion_is_reported_once(tmp_path, capsys):
    closure, cl = _partial_closure(tmp_path)
    out = tmp_path / "o"
    code = main(["continuum", "run", str(_case(tmp_path, "phi = 22.0\n")), "--closure", str(closure),
                 "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "phi = 22 (file: not fitted)" in err
    summary = json.loads((out / "summary.json").read_text())
    val = summary["validity"]
    assert val["outside"]
    # the dam break's floor is horizontal (and its bed steps at the dam); the calibration ran at 30 deg only
    slope = val["checked"]["slope_deg"]
    assert slope["calibrated"] == [30.0, 30.0] and slope["run"][0] == 0.0
    assert slope["beyond_deg"] == max(30.0 - slope["run"][0], slope["run"][1] - 30.0) >= 30.0
    assert err.count("left the closure's validity range") == 1
    assert val["message"] in err
    # the h/d excursion factor, recomputed from the solution file
    import h5py
    with h5py.File(out / "solution.h5") as f:
        h, u = f["h"][...], f["U"][...]
    d = cl["values"]["d"]
    flowing = (h > d) & (abs(u) > 1e-3)
    lo, hi = cl["validity"]["h_over_d"]
    hd = h[flowing] / d
    expected = max(hd.max() / hi if hd.max() > hi else 1.0, lo / hd.min() if hd.min() < lo else 1.0)
    assert abs(val["checked"]["h_over_d"]["beyond_factor"] - expected) < 1e-9 * expected
