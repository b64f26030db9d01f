"""The quick demo end to end (real LAMMPS, real HDF5, the real solver): a three-slope tiny campaign,
analysis, calibration, the continuum hand-off, the verification report, and the combined report,
which `granflow report` rebuilds from the files alone."""
from __future__ import annotations

import json

from continuum.models.closures import Closure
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
    assert len(fits["parity"]["q_dem"]) == 3
    for r in ("r_h", "r_U", "r_C"):
        # the quick campaign has one channel width: the width law is refused with its reason
        ex = closure["fit_quality"]["ratios"][r]["extrapolation"]
        assert ex["value"] is None and "one channel width" in ex["note"]
    loaded = Closure.from_json(out / "closure.json")    # the continuum model's reader accepts it
    assert loaded.d == 0.75e-3 and loaded.e1 == closure["values"]["e1"]
    text = report.read_text()
    for section in ("## DEM campaign", "## Calibrated closure", "## Continuum runs", "## Verification", "## Run times"):
        assert section in text
    for png in ("calibration_fits.png", "calibration_parity.png", "calibration_ratios.png"):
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
