"""The erosion/deposition law at the static/flowing interface (continuum.models.granular_erosion).

Outside answers: a uniform layer failing on an erodible inclined plane, whose static bed sinks
at the law's rate and whose momentum follows the ODE dQ3/dt = g (sin theta - cos theta mu) W(z_s)
(scipy solve_ivp), at first order in dt (at second order, order 2); material at rest below its friction angle stays exactly
at rest over an erodible bed; solids are conserved to round-off while the bed erodes.
"""
import functools
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from continuum.cases.case import Case
from continuum.core.solver import solve
from continuum.errors import CaseError
from continuum.models.registry import shape_factor

ROOT = Path(__file__).resolve().parents[3]
THETA = 30.0          # deg, the plane
V_E = 0.05            # m/s, erosion_speed
ETA = 0.5             # m, the layer's surface (rigid base at 0)


def plane_case(cfl, t_end=0.2, order=1):
    return Case.from_dict({
        "model": "granular", "name": "erodible plane",
        "grid": {"x_min": 0.0, "x_max": 0.1, "cells": 10},
        "initial": {"kind": "dam_break", "x0": 0.0, "eta_left": ETA, "eta_right": ETA},
        "numerics": {"solver": "hllem", "order": order, "cfl": cfl},
        "boundary": {"left": "periodic", "right": "periodic"},
        "parameters": {"rigid_base": 0.0, "plane_angle": THETA, "erosion_speed": V_E},
        "run": {"t_end": t_end, "snapshots": 4},
    })


def plane_ode(case, t):
    """(z_s(t), Q3(t)) of the uniform layer from the law, by scipy: the resting layer fails at
    once (tan theta > sin phi_start), its static bed sinks at E = v_e (sin theta - sin atan(sin phi_s)),
    and gravity minus friction acts on the solids above it, W = C* (eta - z_s) - M."""
    v = case.parameter_values
    cs, h_r = v["c_star"], v["rest_layer"] * v["d"]
    m = v["rest_dilation"] * cs * h_r
    th, mu = math.radians(THETA), math.sin(math.radians(v["phi"]))
    # the drive is gravity along the surface per unit weight, sin theta; the threshold is the
    # shallow model's Coulomb slope tan = sin phi_s, as gravity along it: sin(atan(sin phi_s))
    e = V_E * (math.sin(th) - math.sin(math.atan(mu)))
    a = v["g"] * (math.sin(th) - math.cos(th) * mu)
    sol = solve_ivp(lambda _, y: [-e, a * (cs * (ETA - y[0]) - m)], (0.0, t), [ETA - h_r, 0.0],
                    rtol=1e-12, atol=1e-15)
    return sol.y[0, -1], sol.y[1, -1]


def _plane_q3_errors(order, cfls):
    """Relative error of Q3 at 0.2 s against ``plane_ode`` and the steps taken, per CFL number."""
    errors, steps = [], []
    for cfl in cfls:
        case = plane_case(cfl, order=order)
        sol = solve(case)
        f = {k: v[-1] for k, v in sol.fields.items()}
        p = case.spec.param_vector(case.parameter_values)
        q3 = shape_factor(f["C"], p) * f["C"] * f["h"] * f["U"]
        z_s, q3_exact = plane_ode(case, sol.t[-1])
        assert np.abs(f["z_b"] - z_s).max() <= 1e-12
        errors.append(abs(q3[0] - q3_exact) / q3_exact)
        steps.append(sol.steps)
    return errors, steps


def test_second_order_on_an_erodible_plane_follows_the_law_ode_at_order_two():
    """The same layer at second order: its source weighs the layer above the bed at t + dt/2
    (granular_erosion.half_step_bed). Measured: 0.85 / 0.21 / 0.053 % at CFL 0.2 / 0.1 / 0.05,
    order 2.00; with the bed of the step's start the errors were the first-order ones."""
    errors, steps = _plane_q3_errors(2, (0.2, 0.1, 0.05))
    for k in range(2):
        order = math.log(errors[k] / errors[k + 1]) / math.log(steps[k + 1] / steps[k])
        assert 1.8 < order < 2.3, (errors, steps)
    assert errors[-1] < 1e-3


def test_uniform_layer_on_an_erodible_plane_follows_the_law_ode():
    errors, steps = [], []
    for cfl in (0.2, 0.1):
        case = plane_case(cfl)
        sol = solve(case)
        f = {k: v[-1] for k, v in sol.fields.items()}
        p = case.spec.param_vector(case.parameter_values)
        q3 = shape_factor(f["C"], p) * f["C"] * f["h"] * f["U"]
        z_s, q3_exact = plane_ode(case, sol.t[-1])
        # uniform: every cell alike; the bed sinks at the law's constant rate (explicit: exact)
        assert np.ptp(q3) <= 1e-12 * abs(q3_exact)
        assert np.abs(f["z_b"] - z_s).max() <= 1e-12
        errors.append(abs(q3[0] - q3_exact) / q3_exact)
        steps.append(sol.steps)
        assert sol.conservation_error["Q1"] < 1e-13
    # first order in dt (gravity and friction act on the solids above the bed of the step's
    # start); measured: 2.1 % and 0.93 % at 57 and 116 steps, order 1.14 in the mean step
    assert errors[1] < 0.015
    order = math.log(errors[0] / errors[1]) / math.log(steps[1] / steps[0])
    assert 0.8 < order < 1.4, (errors, steps, order)


@pytest.mark.parametrize("solver", ("hllem", "rusanov", "osher"))
@pytest.mark.parametrize("order", (1, 2))
def test_pile_below_its_friction_angle_stays_exactly_at_rest_over_an_erodible_bed(solver, order):
    d = tomllib.loads((ROOT / "cases" / "granular_pile_below_friction.toml").read_text())
    d["grid"]["cells"] = 100
    d["numerics"].update(solver=solver, order=order)
    d["run"].update(t_end=1.0, snapshots=4)
    d["parameters"]["erosion_speed"] = 1.0
    sol = solve(Case.from_dict(d))
    assert np.abs(sol.fields["U"]).max() == 0.0
    assert np.abs(sol.fields["eta"] - sol.fields["eta"][0]).max() <= 1e-14


def erodible_dam_break(cells=100, t_end=0.3, order=1, **params):
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break_erodible.toml").read_text())
    d["grid"]["cells"] = cells
    d["numerics"]["order"] = order
    d["run"].update(t_end=t_end, snapshots=6)
    d["parameters"].update(params)
    return Case.from_dict(d)


@pytest.mark.parametrize("order", (1, 2))
def test_erodible_dam_break_conserves_solids_and_erodes_a_finite_depth(order):
    sol = solve(erodible_dam_break(order=order))
    assert sol.conservation_error["Q1"] < 1e-13
    erosion = (sol.fields["z_b"][0] - sol.fields["z_b"]).max()
    assert 0.05 < erosion < 0.9     # the law, not the rigid base at 0 (1.2 m down), sets it


def test_sanity_erosion_speed_zero_is_the_model_without_the_law():
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break.toml").read_text())
    d["grid"]["cells"] = 60
    d["run"].update(t_end=0.2, snapshots=2)
    a = solve(Case.from_dict(d))
    d["parameters"]["erosion_speed"] = 0.0
    b = solve(Case.from_dict(d))
    for k in a.fields:
        assert np.array_equal(a.fields[k], b.fields[k])


@pytest.mark.parametrize("value", (-1.0, 100.0))
def test_bad_erosion_speed_is_refused_in_one_line(value):
    d = tomllib.loads((ROOT / "cases" / "granular_dam_break_erodible.toml").read_text())
    d["parameters"]["erosion_speed"] = value
    with pytest.raises(CaseError, match=r"^parameters\.erosion_speed = .* m/s is outside the allowed range \[0, 100\)"):
        solve(Case.from_dict(d))


def test_under_the_law_max_flow_depth_and_an_unreached_rigid_base_change_nothing():
    """The issue's requirement, at 100 cells: the eroded depth is the law's, so the safety bound
    on the flowing depth and a rigid base the erosion never reaches cannot matter; one it
    reaches does."""
    base = solve(erodible_dam_break(t_end=0.6))
    for params in ({"max_flow_depth": 1.0}, {"max_flow_depth": 100.0}, {"rigid_base": -1.0}):
        other = solve(erodible_dam_break(t_end=0.6, **params))
        for k in ("h", "U", "eta"):
            assert np.array_equal(base.fields[k], other.fields[k]), params
    reached = solve(erodible_dam_break(t_end=0.6, rigid_base=0.97))
    assert np.abs(reached.fields["eta"] - base.fields["eta"]).max() > 1e-3


@pytest.mark.parametrize("eta, m", [(1.1452, 9.4e-5), (1.30, 2e-6), (1.05, 1e-3)],
                         ids=["pit below the step", "layer above the step", "dilated layer"])
def test_static_step_thrust_is_the_fixed_q_path_integral(eta, m):
    """The thrust a side feels when its layer is seen on the higher static bed z* against the
    path integral of g (h^2/2) dC as the bed rises from its own z_s to z* at fixed Q, summed on
    a fine grid of bed levels (C and h from the recovery at each level)."""
    from continuum.models import granular as gr
    from continuum.models import granular_geometry as gg
    from continuum.models.geometry import with_geometry

    case = erodible_dam_break()
    p = tuple(float(v) for v in case.spec.param_vector(case.parameter_values))
    cs = p[gr.P_CSTAR]
    z_own, z_star = 0.988, 1.1547
    q = (cs * eta - m, eta, 0.05)             # Q1 = C* Q2 - M; moving (compact unless M is large)
    _, (_, _, thrust) = gg._above_static_step(q, with_geometry(p, 1.0, z_own), with_geometry(p, 1.0, z_star))
    z = np.linspace(z_own, z_star, 200_001)
    h = np.empty_like(z)
    c = np.empty_like(z)
    for i, zi in enumerate(z):
        h[i], _, _, c[i], _ = gr.primitive(q, with_geometry(p, 1.0, zi))
    path = float(np.sum(p[gr.P_G] * 0.25 * (h[1:] ** 2 + h[:-1] ** 2) * np.diff(c)))
    assert thrust == pytest.approx(path, rel=1e-4, abs=1e-12)


def _compact_moving_state(p, eta, z_s, u):
    """Q of a compact layer eta - z_s deep moving at u over the static bed z_s (the closure's
    depth for compact material exceeds the column, so the column above z_s flows)."""
    from continuum.models import granular as gr

    cs = p[gr.P_CSTAR]
    c = p[gr.P_CREST]
    h = eta - z_s
    return (c * h + cs * z_s, eta, float(gr.alpha_of_c(c, p)) * c * h * u)


def _along(slope):
    """Gravity along a surface of slope tan(theta) per unit weight: sin(theta)."""
    return math.sin(math.atan(slope))


@pytest.mark.parametrize("surface_slope, buried", [(0.05, True), (0.45, False), (0.36, False)],
                         ids=["gentler than sin phi: deposits", "steeper than sin phi_start: erodes",
                              "between the angles: neither"])
def test_deposition_rate_buries_at_the_law_rate_and_keeps_the_layer_velocity(surface_slope, buried):
    """One step of the law on a compact layer against its formula, with the drive and the
    thresholds as gravity along the surface (sin atan): where the surface (falling along the
    motion) is gentler than sin(phi) the bed rises by dt v_d (S(sin phi) - S(s)) and the layer
    above keeps its velocity (the buried grains take their momentum with them); steeper than
    sin(phi_start) it erodes at v_e (S(s) - S(sin phi_s)); between the two nothing moves. The
    neighbours' beds are level with the cell's, so the stable-bed bound does not act."""
    from continuum.models import granular as gr
    from continuum.models import granular_erosion as ge
    from continuum.models.geometry import with_geometry

    case = erodible_dam_break(phi_start=24.0, deposition_speed=2.0)
    p0 = tuple(float(v) for v in case.spec.param_vector(case.parameter_values))
    dt, dx, eta, z_s, u = 1e-3, 0.01, 1.0, 0.9, 0.3
    p = with_geometry(p0, 1.0, z_s)
    q = _compact_moving_state(p, eta, z_s, u)
    q_minus = (0.0, eta + surface_slope * dx, 0.0)       # the surface falls along +x
    q_plus = (0.0, eta - surface_slope * dx, 0.0)
    z_new, q3 = ge.bed_update(q, q_minus, q_plus, p, dt, dx, 0.0, z_s, z_s)
    mu, mu_s = math.sin(math.radians(20.0)), math.sin(math.radians(24.0))
    if buried:
        assert z_new == pytest.approx(z_s + dt * 2.0 * (_along(mu) - _along(surface_slope)), rel=1e-12)
        h, u_new, zb, c, _ = gr.primitive((q[0], q[1], q3), with_geometry(p0, 1.0, z_new))
        assert h == pytest.approx(eta - z_new, rel=1e-12)
        assert u_new == pytest.approx(u, rel=1e-10)
        assert 0.0 < q3 < q[2]
    elif surface_slope > mu_s:
        assert z_new == pytest.approx(z_s - dt * 1.0 * (_along(surface_slope) - _along(mu_s)), rel=1e-12)
        assert q3 == q[2]
    else:
        assert (z_new, q3) == (z_s, q[2])


@pytest.mark.parametrize("moving", [True, False], ids=["under a moving layer", "at rest"])
def test_static_bed_steeper_than_its_failure_plane_beside_a_lower_bed_fails(moving):
    """A cell whose neighbour's static bed lies 0.1 m lower (a face of slope 10 over dx = 1 cm)
    keeps its bed no higher than that bed plus dx tan(pi/4 + phi'/2), Rankine's active failure
    plane for the model's static friction tan(phi') = sin(phi_start); the grains above join the
    layer (Q is untouched). The surface is level, so the law itself neither erodes nor deposits
    (and a cell at rest would re-form its bed at eta - h_r, far above). A face gentler than the
    plane but steeper than the surface holds at rest stands: it fails only under a moving layer,
    at the erosion rate."""
    from continuum.models import granular_erosion as ge
    from continuum.models.geometry import with_geometry

    case = erodible_dam_break(phi_start=24.0)
    p0 = tuple(float(v) for v in case.spec.param_vector(case.parameter_values))
    dt, dx, eta, z_s = 1e-3, 0.01, 1.0, 0.9
    p = with_geometry(p0, 1.0, z_s)
    q = _compact_moving_state(p, eta, z_s, 0.3 if moving else 0.0)
    level = (0.0, eta, 0.0)
    failure = math.tan(math.pi / 4 + 0.5 * math.atan(math.sin(math.radians(24.0))))    # 1.51
    z_new, q3 = ge.bed_update(q, level, level, p, dt, dx, 0.0, z_s - 0.1, z_s)
    assert z_new == pytest.approx(z_s - 0.1 + dx * failure, rel=1e-12)
    assert q3 == q[2]
    if moving:
        # a face at 0.9 of the failure plane's slope (53 deg, far above the 22 deg the surface
        # holds at rest) stands
        lower = z_s - 0.9 * dx * failure
        assert ge.bed_update(q, level, level, p, dt, dx, 0.0, lower, z_s)[0] == z_s


@pytest.mark.parametrize("order", (1, 2))
def test_dam_break_deposit_lies_between_the_stop_and_start_angles(order):
    """The issue's requirement, on cases/granular_dam_break_hysteresis.toml (phi 20, phi_start
    25 deg, deposition rate 10 m/s) at 300 cells: the friction is sin(angle), so a surface holds
    at rest up to tan(slope) = sin 25 deg (22.91 deg) and a thick layer decelerates below
    tan(slope) = sin 20 deg (18.88 deg). The collapse comes to rest (every cell, exactly), with
    its fitted deposit slope and twice its standard error inside that band (measured: 21.41 +-
    0.08 deg at order 1, 22.24 +- 0.04 at order 2). Without the deposition rate the layer
    overshoots the stop angle (12.7 deg): the rate, not the regularisation, decides the deposit.
    (Before the static bed failed along Rankine's plane, i.e. with the bed bounded by the
    surface's own angle at rest: 14.5 deg, below the band.)"""
    from continuum.cases.deposit import deposit_summary

    d = tomllib.loads((ROOT / "cases" / "granular_dam_break_hysteresis.toml").read_text())
    d["grid"]["cells"] = 300
    d["numerics"]["order"] = order
    stop = math.degrees(math.atan(math.sin(math.radians(20.0))))
    start = math.degrees(math.atan(math.sin(math.radians(25.0))))
    sol = solve(Case.from_dict(d))
    dep = deposit_summary(sol, phi_deg=20.0)
    slope, err = dep["deposit_slope_deg"], dep["deposit_slope_stderr_deg"]
    assert stop < slope - 2.0 * err and slope + 2.0 * err < start, (slope, err)
    assert dep["largest_final_speed_m_s"] == 0.0
    assert sol.conservation_error["Q1"] < 1e-13
    if order == 1:
        d["parameters"]["deposition_speed"] = 0.0
        without = deposit_summary(solve(Case.from_dict(d)), phi_deg=20.0)
        assert without["deposit_slope_deg"] + 2.0 * without["deposit_slope_stderr_deg"] < stop


@functools.lru_cache(maxsize=None)
def _rest_layer_sensitivity(order):
    from continuum.verification import granular_sensitivity as gs

    rows = tuple(v for v in gs.EROSION_VARIANTS if v[0].startswith(("baseline", "rest_layer")))
    return gs.erosion_sensitivity(rows, cells=300, order=order)


REST_METRICS = ("largest_erosion_m", "largest_speed_m_s", "kinetic_rest_from_s", "deposit_slope_deg")


@pytest.mark.parametrize("order", (1, 2))
@pytest.mark.parametrize("metric", REST_METRICS)
def test_erodible_dam_break_does_not_depend_on_the_resting_layer(order, metric):
    """The issue's requirement on the erodible dam break (300 cells, 2 s): the eroded depth, the
    peak speed, the time to rest (kinetic energy below 1e-4 of its peak) and the deposit slope
    change by less than 10 % when the resting layer (the case's 0.3 grain) is 10 times thicker
    or thinner (before the stable static bed: +166 % in the peak speed and +13 % in the slope at
    first order). With the former 1-grain layer the 10-grain row lowered the second-order peak
    speed by 11.2 %: a sheet as deep as the front (the sensitivity's THICK_RESTING_LAYERS rows)."""
    t = _rest_layer_sensitivity(order)
    assert len(t) == 3
    assert np.isfinite(t[metric]).all()
    assert (t[f"change_{metric}"].abs() < 0.10).all(), t[metric].tolist()


@pytest.mark.parametrize("phi_start, band, final_speed", [(25.0, None, 1e-3), (0.0, 0.5, 0.05)])
def test_thin_sheets_on_the_hysteresis_deposit_come_to_rest_at_second_order(phi_start, band, final_speed):
    """A sheet as thin as the resting layer on the deposit's stepped static bed must stop where
    the surface is gentler than its friction (it weighs tan(slope) against mu(h) >= sin(phi)).
    At second order such sheets got faces whose surfaces moved by more than the sheet is deep,
    clamped at the resting layer's depth on a base below the static bed, and the Riemann solvers
    gave them forces they do not feel: with the 0.3-grain resting layer the hysteresis dam break
    (300 cells) kept sheets running at up to 1 m/s for 15 s, its kinetic energy growing, and the
    deposit fell below the stop angle; in this test's run (the case's 60 snapshots) 15.5 deg with
    the fastest cell at 1.41 m/s at 15 s, and 9.8 deg, 1.67 m/s without hysteresis. Now: at rest, the deposit in the band
    (measured 22.2 deg); without hysteresis within `band` deg of the single surface angle (18.6
    against 18.88 deg), a sheet creeping at mm/s at 15 s (with one angle nothing holds a surface
    layer thicker than the resting one above it: the law's own creep)."""
    from continuum.cases.deposit import deposit_summary

    d = tomllib.loads((ROOT / "cases" / "granular_dam_break_hysteresis.toml").read_text())
    assert d["parameters"]["rest_layer"] == 0.3
    d["numerics"]["order"] = 2
    d["parameters"]["phi_start"] = phi_start
    stop = math.degrees(math.atan(math.sin(math.radians(20.0))))
    start = math.degrees(math.atan(math.sin(math.radians(max(phi_start, 20.0)))))
    dep = deposit_summary(solve(Case.from_dict(d)), phi_deg=20.0)
    slope, err = dep["deposit_slope_deg"], dep["deposit_slope_stderr_deg"]
    assert dep["largest_final_speed_m_s"] < final_speed, dep["largest_final_speed_m_s"]
    if band is None:
        assert stop < slope - 2.0 * err and slope + 2.0 * err < start, (slope, err)
    else:
        assert abs(slope - stop) < band, (slope, err)


@pytest.mark.parametrize("params, message", [
    ({"deposition_speed": -1.0}, r"^parameters\.deposition_speed = -1\.0 m/s is outside the allowed range \[0, 100\)"),
    ({"deposition_speed": 1.0, "erosion_speed": 0.0}, r"^parameters\.deposition_speed = 1\.0 m/s needs the erosion law"),
])
def test_bad_deposition_speed_is_refused_in_one_line(params, message):
    with pytest.raises(CaseError, match=message):
        solve(erodible_dam_break(**params))
