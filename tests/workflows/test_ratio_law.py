"""The saturating wall-ratio law (workflows/ratio_law.py) on synthetic ratios of known law."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import curve_fit

from workflows.ratio_law import confidence_band, fit_ratio, predict

WIDTHS = np.array([10.0, 20.0, 40.0, 80.0, 133.0])


def _law(w, r_inf, b1, b2):
    return r_inf + b1 / w + b2 / w ** 2


def test_parameters_and_covariance_match_scipy_curve_fit():
    # an independent weighted fit of the same model (scipy, relative sigma)
    rng = np.random.default_rng(3)
    sigma = np.array([0.03, 0.02, 0.02, 0.015, 0.02])
    r = _law(WIDTHS, 1.3, 2.0, -4.0) + rng.normal(0, sigma)
    fit = fit_ratio(r, sigma, WIDTHS, target_width_over_d=133.0)
    popt, pcov = curve_fit(_law, WIDTHS, r, p0=[1, 1, 0], sigma=sigma, absolute_sigma=False,
                           xtol=1e-15, ftol=1e-15, gtol=1e-15)
    got = [fit["parameters"][k]["value"] for k in ("r_inf", "b_d_over_W", "b_d_over_W_sq")]
    np.testing.assert_allclose(got, popt, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(fit["covariance"]), pcov, rtol=1e-5)
    assert fit["dof"] == 2 and not fit["extrapolation"]["outside"]


@pytest.mark.parametrize("b2", [0.0, -6.0])
def test_r_inf_interval_covers_the_truth_95_of_100(b2):
    # coverage of the reported 95 % interval of r_inf, measured over 100 seeds
    sigma = np.full(WIDTHS.size, 0.02)
    hits = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        r = _law(WIDTHS, 1.35, 1.5, b2) + rng.normal(0, sigma)
        lo, hi = fit_ratio(r, sigma, WIDTHS, target_width_over_d=133.0)["r_inf"]["confidence_interval"]
        hits += lo <= 1.35 <= hi
    assert 88 <= hits <= 99


def test_level_off_and_band_contain_the_law():
    sigma = np.full(WIDTHS.size, 0.01)
    r = _law(WIDTHS, 1.2, 1.0, 0.0)
    fit = fit_ratio(r, sigma, WIDTHS, target_width_over_d=133.0)
    w = np.array([5.0, 50.0, 1e6])
    np.testing.assert_allclose(predict(fit, w), _law(w, 1.2, 1.0, 0.0), atol=1e-9)
    lo, hi = confidence_band(fit, w)
    assert np.all(lo <= hi)
    np.testing.assert_allclose(fit["r_inf"]["value"], 1.2, atol=1e-9)


def test_extrapolation_is_flagged_with_its_distance():
    r = _law(WIDTHS[:3], 1.3, 2.0, 0.0)
    fit = fit_ratio(r, None, WIDTHS[:3], target_width_over_d=133.0)
    assert fit["extrapolation"]["outside"]
    assert fit["extrapolation"]["factor"]["width_over_d"] == pytest.approx(133.0 / 40.0)
    assert fit["terms"] == ["r_inf", "b_d_over_W"]          # three widths: no quadratic term


def test_too_few_widths_is_not_fitted_with_a_reason():
    fit = fit_ratio([1.2, 1.21], [0.01, 0.01], [10.0, 10.0], target_width_over_d=133.0)
    assert not fit["converged"] and "width" in fit["reason"]
    fit = fit_ratio([1.2, 1.3], [0.01, 0.01], [10.0, 20.0], target_width_over_d=133.0)
    assert not fit["converged"] and "needs at least 3" in fit["reason"]


def test_depth_term_joins_when_the_depth_varies():
    w = np.array([10.0, 20.0, 40.0, 40.0, 40.0, 80.0])
    h = np.array([12.0, 12.0, 6.0, 12.0, 24.0, 12.0])
    r = 1.3 + 2.0 / w + 0.01 * (h - 12.0)
    fit = fit_ratio(r, np.full(w.size, 0.01), w, h, target_width_over_d=133.0, target_h_over_d=12.0)
    assert fit["terms"] == ["r_inf", "b_d_over_W", "b_h_over_d"]
    assert fit["parameters"]["b_h_over_d"]["value"] == pytest.approx(0.01, abs=1e-9)
    assert fit["at_target"]["value"] == pytest.approx(1.3 + 2.0 / 133.0, abs=1e-9)


def test_chi2_p_value_matches_scipy_and_rejects_a_law_the_runs_do_not_follow():
    # runs from the law with their true errors: the chi^2 test rejects about REJECT_P of seeds
    # (here none of 200); runs from a log law in W (never levels off) at the same errors: every seed
    from scipy import stats

    from workflows.ratio_law import REJECT_P

    sigma = np.full(WIDTHS.size, 0.005)
    rejected_law, rejected_log = 0, 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        fit = fit_ratio(_law(WIDTHS, 1.35, 1.5, -6.0) + rng.normal(0, sigma), sigma, WIDTHS, target_width_over_d=133.0)
        chi2 = float(np.sum((np.asarray(fit["residuals"]) / sigma) ** 2))
        assert fit["p_value"] == pytest.approx(stats.chi2.sf(chi2, fit["dof"]), rel=1e-12)
        rejected_law += fit["rejected"]
        log = 1.0 + 0.3 * np.log(WIDTHS / 10.0) + rng.normal(0, sigma)
        rejected_log += fit_ratio(log, sigma, WIDTHS, target_width_over_d=133.0)["rejected"]
    assert REJECT_P == 1e-3 and rejected_law <= 2 and rejected_log == 200
    # without standard errors there is no chi^2 to test
    assert fit_ratio(_law(WIDTHS, 1.35, 1.5, 0.0), None, WIDTHS, target_width_over_d=133.0)["rejected"] is False


def test_froude_term_separates_width_and_froude_like_scipy():
    # a width series whose slope (so Fr) changes with the width: r = r_inf + b d/W + c (Fr - Fr_t);
    # against scipy's weighted fit of the same model, read at the target Fr
    rng = np.random.default_rng(5)
    fr = np.array([0.8, 1.4, 1.8, 2.1, 2.3])
    sigma = np.full(WIDTHS.size, 0.01)
    r = 1.2 + 3.0 / WIDTHS + 0.25 * (fr - 2.3) + rng.normal(0, sigma)
    fit = fit_ratio(r, sigma, WIDTHS, froude=fr, target_froude=2.3, target_width_over_d=133.0)
    assert fit["terms"] == ["r_inf", "b_d_over_W", "b_d_over_W_sq", "b_Fr"]

    def model(x, a, b1, b2, c):
        w, f = x
        return a + b1 / w + b2 / w ** 2 + c * (f - 2.3)
    popt, pcov = curve_fit(model, (WIDTHS, fr), r, p0=[1, 1, 0, 0], sigma=sigma, absolute_sigma=False,
                           xtol=1e-15, ftol=1e-15, gtol=1e-15)
    got = [fit["parameters"][k]["value"] for k in ("r_inf", "b_d_over_W", "b_d_over_W_sq", "b_Fr")]
    np.testing.assert_allclose(got, popt, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.asarray(fit["covariance"]), pcov, rtol=1e-5)
    assert fit["at_target"]["value"] == pytest.approx(model((133.0, 2.3), *popt), rel=1e-9)
