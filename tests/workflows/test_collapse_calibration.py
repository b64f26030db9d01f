"""The collapse calibration of v_e and v_d on synthetic twins whose rates are known: it recovers
them from exact data and its intervals cover them at their nominal rate under noise."""
import numpy as np
import pytest

from workflows.collapse_calibration import fit_rates

VE = np.geomspace(0.2, 5.0, 13)
VD = np.geomspace(0.3, 100.0, 10)
OBS = ["erosion", "runout", "deposit"]
TRUE = (0.8, 8.0)
# six "jobs": geometry factors (aspect ratio, bed depth) that scale and bend each measure
GEOMETRY = [(1.0, 1.0), (1.1, 0.9), (0.6, 1.4), (1.8, 0.7), (1.0, 0.5), (0.9, 1.6)]


def _model(ve, vd, g, k):
    """Measures of a made-up twin, nonlinear in both rates: an erosion that saturates at the bed's
    depth, a runout that the deposition shortens, a deposit that steepens with it."""
    erosion = 3e-3 * k * np.tanh(g * (ve / 0.7) ** 2)
    runout = 12e-3 * g * (1.0 + 3.0 / (1.0 + vd)) ** 0.5 * ve ** 0.1
    deposit = 14.0 * (vd / (vd + 3.0)) ** 0.5 * (1.0 - 0.1 * np.log(ve)) / g ** 0.3
    return np.array([erosion, runout, deposit])


def _table():
    a, b = np.meshgrid(VE, VD, indexing="ij")
    return np.array([_model(a, b, g, k) for g, k in GEOMETRY])


def _observed(rng=None, sigma=0.0):
    y = np.array([_model(*TRUE, g, k) for g, k in GEOMETRY])
    if rng is not None:
        y = y * np.exp(rng.normal(0.0, sigma, y.shape))
    return y


def test_exact_data_give_back_the_rates_that_made_them():
    # through the interpolating spline (smoothing 0) to the spline's accuracy, and through the
    # default smoothing (meant for the twin's cell-quantised measures) well inside the intervals
    fit = fit_rates(_table(), _observed(), VE, VD, OBS, smoothing=0.0)
    assert fit["converged"] and fit["dof"] == 18 - 2
    assert fit["rates"]["erosion_speed"]["value_m_s"] == pytest.approx(TRUE[0], rel=1e-3)
    assert fit["rates"]["deposition_speed"]["value_m_s"] == pytest.approx(TRUE[1], rel=1e-3)
    assert fit["residual_std_log"] < 1e-3 and not fit["on_grid_edge"]
    smoothed = fit_rates(_table(), _observed(), VE, VD, OBS)
    assert smoothed["rates"]["erosion_speed"]["value_m_s"] == pytest.approx(TRUE[0], rel=1e-2)
    assert smoothed["rates"]["deposition_speed"]["value_m_s"] == pytest.approx(TRUE[1], rel=3e-2)


def test_the_intervals_cover_the_true_rates_at_their_nominal_level():
    # 100 noisy DEM sets (8 % relative scatter, about the two packings' spread): the Student-t
    # intervals on the fit's 16 degrees of freedom should hold the truth in about 95 of them
    rng = np.random.default_rng(7)
    table = _table()
    hits = np.zeros(2, int)
    for _ in range(100):
        fit = fit_rates(table, _observed(rng, 0.08), VE, VD, OBS)
        assert fit["converged"]
        for k, name in enumerate(("erosion_speed", "deposition_speed")):
            lo, hi = fit["rates"][name]["interval_m_s"]
            hits[k] += lo <= TRUE[k] <= hi
    assert 89 <= hits[0] <= 100 and 89 <= hits[1] <= 100, hits


def test_a_missing_dem_value_is_left_out_and_named():
    obs = _observed()
    obs[2, 2] = np.nan   # job 2 has no deposit
    fit = fit_rates(_table(), obs, VE, VD, OBS)
    assert fit["n"] == 17
    assert fit["left_out"] == [{"job": 2, "observable": "deposit", "reason": "no DEM value"}]


def test_an_observable_outside_the_table_is_refused():
    with pytest.raises(ValueError, match="fitted: 'rest'"):
        fit_rates(_table(), _observed(), VE, VD, OBS, fitted=("erosion", "rest"))


def test_sanity_the_cli_fits_the_shipped_collapses_through_real_twins(tmp_path, capsys):
    # a sanity check on a coarse grid (4 x 4 rates, 60 cells): the whole chain runs on the shipped
    # DEM collapses, its spline follows direct twin runs, and a refit from the saved table agrees
    import json
    from pathlib import Path

    from workflows.cli import main

    shipped = Path(__file__).resolve().parents[2] / "data" / "collapse" / "collapse.json"
    out = tmp_path / "fit.json"
    args = ["campaign", "collapse-fit", str(shipped), "--erosion-speeds", "0.3:3:4", "--deposition-speeds",
            "1:30:4", "--cells", "60", "-o", str(out)]
    assert main(args) == 0
    first = json.loads(out.read_text())
    assert first["fit"]["converged"] and len(first["jobs"]) == 2
    for check in first["check_at_fit"]:
        assert 0.6 < check["spline_over_direct"] < 1.6, check
    again = tmp_path / "again.json"
    assert main(args[:-1] + [str(again), "--table-from", str(out)]) == 0
    second = json.loads(again.read_text())
    assert second["fit"]["rates"] == first["fit"]["rates"]
    assert "v_e = " in capsys.readouterr().out
    # one job left out of the same table: its rows go, the fit has 3 measures of the other
    one = tmp_path / "one.json"
    dropped = first["jobs"][0]["job"]
    main(args[:-1] + [str(one), "--table-from", str(out), "--exclude", dropped])
    kept = json.loads(one.read_text())
    assert [j["job"] for j in kept["jobs"]] == [first["jobs"][1]["job"]] and kept["fit"]["n"] == 3
    with pytest.raises(SystemExit, match="exclude: nojob is not a job of"):
        main(args[:-1] + [str(one), "--table-from", str(out), "--exclude", "nojob"])


def test_a_malformed_grid_is_refused_with_the_option_named(tmp_path):
    from workflows.cli import main

    with pytest.raises(SystemExit, match="--erosion-speeds: '0.3:3' is not LO:HI:N"):
        main(["campaign", "collapse-fit", str(tmp_path / "x.json"), "--erosion-speeds", "0.3:3", "-o",
              str(tmp_path / "o.json")])
