"""`granflow continuum run --samples`: the closure's uncertainty through the real solver. A closure
without error collapses the band onto the single run; with only phi uncertain, the 5-95 % band
lies between the runs at the ends of phi's 95 % interval (run as plain continuum runs)."""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from synthetic_campaign import synthetic_runs
from workflows.calibrate import calibrate_runs
from workflows.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _setup(tmp_path, cov_names, variances):
    cl = calibrate_runs(synthetic_runs(0, n=6))
    cl["covariance"] = {"names": cov_names, "matrix": np.diag(variances).tolist()}
    closure = tmp_path / "closure.json"
    closure.write_text(json.dumps(cl))
    text = (ROOT / "cases" / "granular_dam_break.toml").read_text()
    if "[closure]\n" not in text:      # the shipped case pins nothing: an empty table to add pins to
        text = text.rstrip("\n") + "\n\n[closure]\n"
    case = tmp_path / "case.toml"
    case.write_text(text.replace("t_end = 1.0", "t_end = 0.5").replace("cells = 300", "cells = 150"))
    return cl, closure, case


def _run(args):
    assert main(args) == 0


def test_zero_error_closure_collapses_the_band_onto_the_single_run(tmp_path):
    cl, closure, case = _setup(tmp_path, ["e1", "c_star", "phi"], [0.0, 0.0, 0.0])
    out = tmp_path / "ens"
    _run(["continuum", "run", str(case), "--closure", str(closure), "--out", str(out), "--samples", "3",
          "--seed", "5", "--workers", "2"])
    with h5py.File(out / "ensemble.h5") as f, h5py.File(out / "solution.h5") as nominal:
        for k in ("eta", "U"):
            assert np.array_equal(f[f"{k}_p05"][...], nominal[k][...])
            assert np.array_equal(f[f"{k}_p95"][...], nominal[k][...])
    spread = json.loads((out / "ensemble.json").read_text())
    for name, e in spread["deposit"].items():
        if e["nominal"] is not None:
            assert e["p05"] == e["p95"] == e["nominal"], name


def test_one_parameter_uncertainty_band_lies_between_the_runs_at_the_interval_ends(tmp_path):
    sigma = 2.0                                                   # deg, phi alone uncertain
    cl, closure, case = _setup(tmp_path, ["phi"], [sigma ** 2])
    phi = cl["values"]["phi"]
    out = tmp_path / "ens"
    _run(["continuum", "run", str(case), "--closure", str(closure), "--out", str(out), "--samples", "16",
          "--seed", "2", "--workers", "2"])
    spread = json.loads((out / "ensemble.json").read_text())
    assert spread["drawn"] == ["phi"] and spread["finished"] == 16
    assert {d["phi"] for d in spread["draws"]} != {phi} and all(d["e1"] == cl["values"]["e1"] for d in spread["draws"])
    ends = {}
    for tag, value in (("low", phi - 1.96 * sigma), ("high", phi + 1.96 * sigma)):
        c = tmp_path / f"case_{tag}.toml"
        c.write_text(case.read_text().replace("[closure]\n", f"[closure]\nphi = {value!r}\n"))
        _run(["continuum", "run", str(c), "--closure", str(closure), "--out", str(tmp_path / tag), "--no-plots"])
        ends[tag] = json.loads((tmp_path / tag / "summary.json").read_text())["deposit"]
    for name, key in (("run_out_m", "moved_to_m"), ("deposit_slope_deg", "deposit_slope_deg")):
        lo, hi = sorted([ends["low"][key], ends["high"][key]])
        e = spread["deposit"][name]
        assert lo <= e["p05"] <= e["p95"] <= hi, (name, lo, e, hi)
    # the slope band is not degenerate: a 2-deg phi spread moves the deposit slope
    s = spread["deposit"]["deposit_slope_deg"]
    assert s["p95"] - s["p05"] > 0.2 * abs(ends["high"]["deposit_slope_deg"] - ends["low"]["deposit_slope_deg"])
