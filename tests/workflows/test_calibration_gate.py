"""The calibration's quality gate and intervals against synthetic campaigns of known closure
(tests/workflows/synthetic_campaign.py): the measured failures of issue 11 are refused with
their reasons, and the reported 95 % intervals cover the true values about 95 times in 100."""
from __future__ import annotations

import math

import numpy as np
from scipy import stats
import pytest

from continuum.models.closures import C_STAR_MAX
from synthetic_campaign import TRUTH, synthetic_runs
from workflows.calibrate import calibrate_runs
from workflows.calibration_summary import summary_lines

TRUE_VALUES = {"e1": TRUTH["e1"], "c_star": TRUTH["c_star"], "alpha_cu": TRUTH["alpha_cu"],
               "beta_cu": TRUTH["beta_cu"], "phi": math.degrees(math.atan(TRUTH["mu_b"]))}


def test_phi_from_one_slope_is_not_fitted():
    # one slope, four widths: tan(slope) is constant, so the "fit" would return the slope itself
    cl = calibrate_runs(synthetic_runs(0, n=4, slopes=[30.0], widths=(8.0, 12.0, 16.0, 20.0)))
    assert cl["values"]["phi"] is None and not cl["complete"]
    assert "1 distinct value(s) of the slope" in cl["not_fitted"]["phi"]
    assert "phi" not in cl["interval95"]
    assert any(line.startswith("NOT FITTED phi") for line in summary_lines(cl))


@pytest.mark.parametrize("seed", range(5))
def test_degenerate_concentration_data_are_not_fitted(seed):
    # X far above E1: C ~ C* E1 / X fixes only the product C* E1; true C* = 0.6
    cl = calibrate_runs(synthetic_runs(seed, n=6, x_range=(0.5, 1.5)))
    assert cl["values"]["c_star"] is None and cl["values"]["e1"] is None
    assert cl["not_fitted"]["c_star"] and cl["not_fitted"]["e1"]
    assert "c_star" not in cl["covariance"]["names"]
    assert cl["fit_quality"]["fits"]["parity"]["rms_relative_error"] is None


def test_concentration_line_intercept_above_c_star_is_refused():
    # C falls steeply with h/d over 10-20 d: the line C(h/d) reaches 0.81 at h/d = 0, above the fitted C*
    cl = calibrate_runs(synthetic_runs(0, n=6, h_d=np.linspace(10.0, 20.0, 6)))
    ch = cl["fit_quality"]["fits"]["c_vs_h_over_d"]
    a0 = ch["parameters"]["a0"]["value"]
    assert a0 > cl["values"]["c_star"]
    assert ch["fitted"] is False and "a0" in ch["reason"] and "<= C*" in ch["reason"]


def test_flow_rate_line_disagreeing_with_the_concentration_fit_is_reported():
    # C rising with X (no dilatancy): the line F1 = a + b C rises, so E1 = -b < 0
    cl = calibrate_runs(synthetic_runs(0, n=6, concentration=lambda X: 0.3 + 0.1 * X))
    flow = cl["fit_quality"]["fits"]["flow_rate"]
    assert flow["derived"]["e1"]["value"] < 0 and flow["fitted"] is False
    cons = cl["fit_quality"]["fits"]["consistency"]
    assert cons["consistent"] is False and "E1 = " in cons["note"] and "<= 0" in cons["note"]
    assert any(line.startswith("(!) consistency") for line in summary_lines(cl))
    assert cl["values"]["e1"] is None


def test_physical_range_of_c_star():
    # data pointing at C* = 0.9 (above the densest packing 0.74) are refused, not clipped
    truth = {**TRUTH, "c_star": 0.9}
    cl = calibrate_runs(synthetic_runs(1, n=8, truth=truth, sigma_c=0.002))
    assert cl["values"]["c_star"] is None
    assert f"(0, {C_STAR_MAX}]" in cl["not_fitted"]["c_star"]


def test_intervals_are_student_t_with_the_fit_dof():
    from scipy.stats import t

    cl = calibrate_runs(synthetic_runs(3, n=4))
    conc = cl["fit_quality"]["fits"]["concentration"]
    assert conc["dof"] == 2 and cl["dof"]["e1"] == 2
    lo, hi = cl["interval95"]["e1"]
    half = (hi - lo) / 2
    assert half == pytest.approx(t.ppf(0.975, 2) * cl["stderr"]["e1"], rel=1e-9)     # 4.30, not 1.96
    # the covariance of the jointly fitted E1 and C* is in closure.json, with its (negative) correlation
    names = cl["covariance"]["names"]
    m = np.array(cl["covariance"]["matrix"])
    i, j = names.index("e1"), names.index("c_star")
    assert m[i, i] == pytest.approx(cl["stderr"]["e1"] ** 2) and m[i, j] < 0
    assert m[i, j] / math.sqrt(m[i, i] * m[j, j]) == pytest.approx(conc["correlation"])


def test_prediction_error_of_the_ratios_uses_the_dof():
    runs = synthetic_runs(4, n=6, widths=(12.0,))                 # one width: r = r_inf + b (h/d - 8)
    cl = calibrate_runs(runs, target_width=0.012, target_depth=8.0)
    ex = cl["fit_quality"]["ratios"]["r_U"]["extrapolation"]
    # independent: numpy's weighted least squares, s^2 = chi^2 / (n - 2), confidence variance
    # x^T cov x, prediction variance x^T cov x + s^2 sigma^2 (a typical run's error)
    x = runs["h_mean"].to_numpy() / 1e-3 - 8.0
    y = runs["r_U"].to_numpy()
    sig = runs["r_U_stderr"].to_numpy() if "r_U_stderr" in runs else np.ones(6)
    A = np.column_stack([np.ones(6), x]) / sig[:, None]
    coef, ssr, *_ = np.linalg.lstsq(A, y / sig, rcond=None)
    s2 = float(ssr[0]) / 4
    cov = np.linalg.inv(A.T @ A) * s2
    xt = np.array([1.0, 0.0])
    se = math.sqrt(xt @ cov @ xt)
    half = stats.t.ppf(0.975, 4) * math.sqrt(se ** 2 + s2 * float(np.median(sig ** 2)))
    assert ex["value"] == pytest.approx(xt @ coef) and ex["stderr"] == pytest.approx(se)
    assert ex["prediction_interval"][1] - ex["value"] == pytest.approx(half)
    assert ex["dof"] == 4 and ex["constrained"]


def test_validity_range_is_recorded():
    runs = synthetic_runs(5, n=6)
    cl = calibrate_runs(runs)
    v = cl["validity"]
    assert v["h_over_d"] == pytest.approx([5.0, 15.0])
    assert v["width_over_d"] == [10.0, 20.0]
    assert v["slope_deg"] == pytest.approx([runs["scene.channel.slope"].min(), runs["scene.channel.slope"].max()])
    assert v["Fr"][0] == pytest.approx(runs["Fr"].min())


@pytest.mark.parametrize("n_runs", [4, 6])
def test_coverage_of_the_95_percent_intervals(n_runs):
    """100 synthetic campaigns: the true values inside the reported 95 % intervals 88-99 times
    (binomial 95 %/100: 2 sigma is 90.6-99.4). With normal quantiles instead of Student t the 4-run
    campaigns covered E1 in about 83 of 100 (issue 11)."""
    hits = {k: 0 for k in TRUE_VALUES}
    for seed in range(100):
        cl = calibrate_runs(synthetic_runs(1000 + seed, n=n_runs))
        assert cl["complete"], cl["not_fitted"]
        for k, true in TRUE_VALUES.items():
            lo, hi = cl["interval95"][k]
            hits[k] += lo <= true <= hi
    assert all(88 <= h <= 99 for h in hits.values()), hits
