"""The quick demo end to end (real LAMMPS, real HDF5, the real solver): a three-slope tiny campaign,
analysis, calibration, the continuum hand-off, the verification report, and the combined report,
which `granflow report` rebuilds from the files alone."""
from __future__ import annotations

import json

import pytest

from continuum.errors import CaseError

from continuum.models.closures import DEFAULTS, Closure
from workflows.campaign import read_results
from workflows.cli import main


def test_quick_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    report = out / "report" / "report.md"
    assert f"Report: {report}" in printed.out
    table = read_results(out / "campaign")
    assert len(table) == 3 and (table["status"] == "done").all()
    closure = json.loads((out / "closure.json").read_text())
    assert closure["format"] == "granflow.closure/1" and sorted(closure["runs"]) == sorted(table["job"])
    fits = closure["fit_quality"]["fits"]
    for name in ("c_vs_h_over_d", "flow_rate", "concentration", "friction"):
        assert fits[name]["converged"], name
        assert all(p["stderr"] is None or p["stderr"] >= 0 for p in fits[name]["parameters"].values())
    assert fits["parity"]["rms_relative_error"] is None          # no parity without E1 and C*
    for r in ("r_h", "r_U", "r_C"):
        # the quick campaign has one channel width: the width law is refused with its reason
        ex = closure["fit_quality"]["ratios"][r]["extrapolation"]
        assert ex["value"] is None and "one channel width" in ex["note"]
    # Three runs leave one degree of freedom to E1, C* and phi: not fitted, with reasons; the demo
    # runs the continuum cases with the thesis's values inline and says so.
    assert not closure["complete"] and {"e1", "c_star", "phi"} <= set(closure["not_fitted"])
    assert all("degree(s) of freedom" in r for r in closure["not_fitted"].values())
    with pytest.raises(CaseError, match="is not fitted"):
        Closure.from_json(out / "closure.json")
    stand_ins = {k: DEFAULTS[k] for k in closure["not_fitted"]}
    loaded = Closure.from_json(out / "closure.json", pinned=stand_ins)   # the continuum reader, values given
    assert loaded.d == 0.75e-3 and loaded.alpha_cu == closure["values"]["alpha_cu"]
    case_text = (out / "continuum" / "granular_dam_break" / "case.toml").read_text()
    assert "stand-in: not fitted" in case_text
    assert "Partial closure" in (out / "continuum" / "NOTE.md").read_text()
    ens = json.loads((out / "continuum" / "granular_dam_break" / "ensemble.json").read_text())
    assert ens["finished"] == 4 and ens["drawn"] == ["alpha_cu", "beta_cu"]   # the rest are stand-ins
    # `granflow calibrate` refuses the partial closure unless --allow-partial
    args = ["calibrate", str(out / "campaign"), "-o", str(tmp_path / "c.json"), "--include-unsteady", "--no-figures"]
    assert main(args) == 3
    assert main(args + ["--allow-partial"]) == 0
    text = report.read_text()
    for section in ("## DEM campaign", "## Calibrated closure", "## Continuum runs", "## Verification", "## Run times"):
        assert section in text
    assert "**Partial closure:**" in text and "| e1 | **not fitted**" in text
    assert "Closure uncertainty: 4 runs" in text and "| run_out_m |" in text
    for png in ("calibration_fits.png", "calibration_parity.png", "calibration_ratios.png", "calibration_residuals.png",
                "calibration_ellipse.png"):
        assert (out / "report" / "figures" / png).stat().st_size > 1000
    assert (out / "verification" / "report.md").exists()
    # The report is a function of the files: deleted and rebuilt, it reads the same.
    import shutil
    shutil.rmtree(out / "report")
    assert main(["report", str(out)]) == 0
    assert report.read_text() == text
    assert (out / "report" / "figures" / "calibration_fits.png").exists()
    # A second demo resumes: every DEM job is skipped.
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    assert "3 already finished, 0 to run" in capsys.readouterr().err


def test_the_demo_leaves_cases_with_their_own_start_angle_to_verify():
    # the hysteresis dam break fixes phi_start = 25 deg against its own phi = 20 deg; the demo's
    # calibrated phi (27 deg) would put the start angle below the dynamic one, which the model refuses
    from workflows.demo import CASES, fixed_start_angle, granular_cases

    fixed = {c.stem: fixed_start_angle(c) for c in granular_cases()}
    assert fixed["granular_dam_break_hysteresis"] == 25.0
    assert fixed["granular_dam_break"] is None and fixed["granular_dam_break_erodible"] is None
    assert fixed_start_angle(CASES / "granular_pile_between_angles.toml") == 25.0
