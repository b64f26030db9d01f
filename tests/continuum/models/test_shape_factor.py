"""The shape factor alpha(C) (continuum/models/shape_factor.py) in the granular kernels: the recovery
against an independent solve of the closure (scipy brentq), the Jacobian's d alpha/dC terms
against finite differences of the flux, and the closure.json field."""
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from continuum.cases.case import Case
from continuum.errors import CaseError
from continuum.models import granular as gr
from continuum.models import granular_waves as gw
from continuum.models.closures import Closure
from continuum.models.registry import GRANULAR, _gr_params
from continuum.models.shape_factor import AlphaLaw
from flux_jacobian import finite_difference_jacobian

# a steep law (alpha falls from 1 to 0.5 within a few % of dilation): the d alpha/dC terms matter
STEEP = Closure(alpha_law=AlphaLaw(alpha_flow=0.5, dilation_scale=0.03))
P_STEEP = _gr_params(dict(GRANULAR.defaults, **STEEP.model_values()))

flowing = st.tuples(st.floats(0.002, 0.5), st.floats(-5.0, 5.0).filter(lambda u: abs(u) > 1e-3),
                    st.floats(-1.0, 1.0))


def closure_c_brentq(h, u, cl):
    """C of C = C* E1 / (E1 + alpha(C) Fr d/h), written out again and solved by scipy."""
    x = abs(u) / math.sqrt(cl.g * h) * cl.d / h
    law = cl.alpha_law

    def alpha(c):
        return law.alpha_flow + (1 - law.alpha_flow) * math.exp(-max(1 - c / cl.c_star, 0.0) / law.dilation_scale)

    return brentq(lambda c: c * (cl.e1 + alpha(c) * x) - cl.c_star * cl.e1, 0.0, cl.c_star, xtol=1e-15, rtol=1e-15)


@settings(max_examples=150, deadline=None)
@given(state=flowing)
def test_closure_concentration_and_recovery_match_a_direct_solve(state):
    h, u, zb = state
    c = closure_c_brentq(h, u, STEEP)
    assert float(STEEP.concentration(np.array([h]), np.array([u]))[0]) == pytest.approx(c, rel=1e-12, abs=1e-15)
    law = STEEP.alpha_law
    alpha = law.alpha_flow + (1 - law.alpha_flow) * math.exp(-(1 - c / STEEP.c_star) / law.dilation_scale)
    q = (c * h + STEEP.c_star * zb, h + zb, alpha * c * h * u)
    m_r = (STEEP.c_star - P_STEEP[gr.P_CREST]) * P_STEEP[gr.P_HREST]
    if (STEEP.c_star - c) * h < m_r or c * h < P_STEEP[gr.P_WEPS]:
        return                                  # the rest regularisation acts (test_granular.py)
    hr, ur, zr, cr, eta = gr.primitive(q, P_STEEP)
    assert hr == pytest.approx(h, rel=1e-9)
    assert cr == pytest.approx(c, rel=1e-9)
    assert ur == pytest.approx(u, rel=1e-9)
    assert zr == pytest.approx(zb, abs=1e-9 * (1 + abs(zb)))


@settings(max_examples=150, deadline=None)
@given(state=flowing)
def test_jacobian_with_alpha_of_c_matches_finite_differences_of_the_flux(state):
    h, u, zb = state
    c = float(STEEP.concentration(np.array([h]), np.array([u]))[0])
    q = np.array([c * h + STEEP.c_star * zb, h + zb, float(STEEP.alpha(c)) * c * h * u])
    a = np.zeros((3, 3))
    gw.jacobian(q, P_STEEP, a)
    fd = finite_difference_jacobian(q, P_STEEP)
    assert np.abs(a - fd).max() <= 1e-5 * np.abs(a).max()


def test_kernel_law_is_the_closure_law_and_one_at_c_star():
    c = np.linspace(0.0, STEEP.c_star, 41)
    kernel = np.array([gr.alpha_of_c(ci, P_STEEP) for ci in c])
    np.testing.assert_allclose(kernel, STEEP.alpha(c), rtol=1e-14)
    assert gr.alpha_of_c(STEEP.c_star, P_STEEP) == 1.0
    assert kernel[0] == pytest.approx(0.5, abs=1e-9)           # exp(-1/0.03) ~ 3e-15
    step = 1e-7
    fd = (gr.alpha_of_c(0.5 + step, P_STEEP) - gr.alpha_of_c(0.5 - step, P_STEEP)) / (2 * step)
    alpha, slope = gr.alpha_and_slope(0.5, P_STEEP)
    assert alpha == gr.alpha_of_c(0.5, P_STEEP) and slope == pytest.approx(fd, rel=1e-6)


def test_closure_json_carries_the_law_and_an_old_file_means_a_constant(tmp_path):
    path = STEEP.write_json(tmp_path / "closure.json")
    back = Closure.from_json(path)
    assert back.alpha_law == STEEP.alpha_law
    data = json.loads(path.read_text())
    assert data["alpha_law"]["alpha_flow"] == 0.5 and data["alpha_law"]["form"] == "exponential"
    del data["alpha_law"]                                       # a closure.json from before the law
    (tmp_path / "old.json").write_text(json.dumps(data))
    old = Closure.from_json(tmp_path / "old.json")
    assert old.alpha_law is None and old.model_values()["alpha_dilation_scale"] == 0.0
    np.testing.assert_allclose(old.alpha([0.3, 0.61]), old.alpha_cu)


def test_inline_tables_and_pins():
    assert Closure.from_mapping({}).alpha_law == AlphaLaw()                 # defaults: the thesis-shaped law
    assert Closure.from_mapping({"alpha_cu": 0.9}).alpha_law is None         # an inline constant
    inline = Closure.from_mapping({"alpha_law": {"alpha_flow": 0.7, "dilation_scale": 0.2}})
    assert inline.alpha_law == AlphaLaw(0.7, 0.2)


def test_a_calibrated_law_reaches_the_solver_unchanged_and_a_pin_is_recorded(tmp_path):
    path = STEEP.write_json(tmp_path / "closure.json")
    case = Case.from_dict({"model": "granular", "grid": {"x_min": 0, "x_max": 1, "cells": 10},
                           "initial": {"kind": "dam_break", "eta_left": 1.2, "eta_right": 1.0},
                           "run": {"t_end": 0.01}})
    p = _gr_params(case.with_closure(path).parameter_values)
    assert (p[gr.P_ALPHA], p[gr.P_ALPHA_SCALE]) == (0.5, 0.03)
    pinned = Case.from_dict({**case.source, "closure": {"alpha_cu": 1.0}}).with_closure(path).closure
    assert pinned.alpha_law is None and pinned.alpha_cu == 1.0
    assert "constant alpha (file: alpha_law alpha_flow = 0.5" in pinned.source


@pytest.mark.parametrize("law, words", [({"alpha_flow": 1.2, "dilation_scale": 0.1}, "alpha_law.alpha_flow = 1.2"),
                                        ({"alpha_flow": 0.6, "dilation_scale": 0.0}, "alpha_law.dilation_scale = 0.0"),
                                        ({"alpha_flow": 0.6}, "alpha_law.dilation_scale is missing"),
                                        ({"alpha_flow": 0.6, "dilation_scale": 0.1, "form": "power"}, "form = 'power'"),
                                        ({"alpha_flow": 0.6, "dilation_scale": 0.1, "n": 2}, "alpha_law.n is not")])
def test_bad_alpha_law_is_one_line(law, words):
    with pytest.raises(CaseError, match=words.replace("(", r"\(")) as err:
        Closure.from_mapping({"alpha_law": law})
    assert "\n" not in str(err.value)


def test_compact_dam_break_with_the_law_behaves_as_alpha_one_and_a_constant_below_one_does_not():
    """Compact material has uniform c over the depth, so alpha = 1 exactly (the physics the former
    per-case pin encoded): the law must give the alpha = 1 collapse, while the constant 0.663 of a
    closure without the law dilates the column and keeps it moving."""
    from continuum.cases.deposit import deposit_summary
    from continuum.verification.granular_sensitivity import alpha_law_sensitivity, sensitivity_case
    from continuum.core.solver import solve

    t = alpha_law_sensitivity(variants=(("law", {}), ("alpha 1", {"alpha_cu": 1.0})), cells=150)
    law, one = t.iloc[0], t.iloc[1]
    assert law.at_rest_from_s == one.at_rest_from_s
    assert law.largest_speed_m_s == pytest.approx(one.largest_speed_m_s, rel=0.02)
    assert law.deposit_slope_deg == pytest.approx(one.deposit_slope_deg, abs=0.1)
    assert law.largest_moving_dilation < 1e-6
    case = sensitivity_case({}, cells=150, t_end=0.5, closure={"alpha_cu": 0.663})
    dep = deposit_summary(solve(case), phi_deg=20.0)
    assert dep["at_rest_from_s"] is None and dep["largest_speed_m_s"] > 5 * one.largest_speed_m_s   # 1.7 m/s by 0.5 s
