"""The deposition law's fit and the decelerating layers' friction: known answers and coverage."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from workflows.deposition_rate import deposition_rate_from_campaign, drop_time, effective_friction, mean_friction
from workflows.erosion_rate import fit_threshold_law

SLOPES = [0.0, 3.0, 6.0, 9.0, 12.0]
V_D = 0.3                                   # m/s
PHI = 20.0                                  # deg: the model's friction angle
SIN_D = math.sin(math.atan(math.sin(math.radians(PHI))))   # its surface angle at rest
NAMES = ("deposition_speed", "sin_theta_d", "theta_d_deg", "phi_deg")


def _rises(v_d=V_D, sin_d=SIN_D, slopes=SLOPES):
    return v_d * (sin_d - np.sin(np.radians(slopes)))


def _fit(slopes, rises, errors):
    return fit_threshold_law(slopes, rises, errors, sign=-1.0, names=NAMES, what="rises")


def test_a_falling_line_gives_back_its_rate_and_friction_angle():
    y = _rises() + 1e-9 * np.array([1, -1, 1, -1, 1])
    fit = _fit(SLOPES, y, np.full(5, 1e-3))
    assert fit["deposition_speed"]["value"] == pytest.approx(V_D, rel=1e-6)
    assert fit["phi_deg"]["value"] == pytest.approx(PHI, abs=1e-5)
    assert fit["rates"] == pytest.approx(list(y))


def test_the_deposition_intervals_cover_the_truth_at_their_level():
    rng = np.random.default_rng(1222)
    truth = _rises()
    sig = np.array([0.1, 0.12, 0.15, 0.2, 0.3]) * truth[-1]
    hits = {"v_d": 0, "sin_d": 0, "phi": 0}
    trials = 400
    for _ in range(trials):
        fit = _fit(SLOPES, truth + sig * rng.standard_normal(5), sig)
        lo, hi = fit["deposition_speed"]["interval"]
        hits["v_d"] += lo <= V_D <= hi
        iv = fit["sin_theta_d"]["interval"]
        hits["sin_d"] += iv is not None and iv[0] <= SIN_D <= iv[1]
        # an end of None: beyond every friction angle the model can take (sin(phi) = tan(theta_d) > 1),
        # i.e. unbounded on that side (the threshold is extrapolated from slopes well below it)
        iv = fit["phi_deg"]["interval"]
        hits["phi"] += iv is not None and (iv[0] is None or iv[0] <= PHI) and (iv[1] is None or PHI <= iv[1])
    for key, n in hits.items():
        assert 0.92 <= n / trials <= 0.98, (key, n / trials)


def test_the_friction_of_a_decelerating_layer_is_its_momentum_balance():
    # a block sliding with Coulomb friction mu on a plane at theta decelerates at
    # g (mu cos(theta) - sin(theta)): the balance must give mu back
    mu, theta = 0.42, 8.0
    a = 9.81 * (mu * math.cos(math.radians(theta)) - math.sin(math.radians(theta)))
    assert effective_friction(theta, a, 0.0)["value"] == pytest.approx(mu, rel=1e-12)


def test_the_mean_friction_interval_covers_the_truth_at_its_level():
    rng = np.random.default_rng(7)
    mu, sig = 0.4, np.array([0.01, 0.02, 0.01, 0.03, 0.015])
    hits, trials = 0, 1000
    for _ in range(trials):
        out = mean_friction(mu + sig * rng.standard_normal(5), sig)
        hits += out["interval"][0] <= mu <= out["interval"][1]
    assert 0.935 <= hits / trials <= 0.965, hits / trials
    out = mean_friction([0.4, 0.4], [0.01, 0.01])
    assert out["phi_deg"]["value"] == pytest.approx(math.degrees(math.asin(0.4)))


def test_the_drop_is_the_end_of_settling_tilt_and_launch():
    assert drop_time({"phases": {"settle": {"time": 0.2}, "tilt": {"time": 0.05}, "launch": {"time": 0.3},
                                 "flow": {"time": 0.0}}}) == pytest.approx(0.55)
    assert drop_time({"phases": {"settle": {"time": 0.2}}}) is None


def test_a_campaign_folder_of_known_arrest_fronts_gives_back_the_law(tmp_path):
    # three jobs as `campaign run` leaves them, each a sheared layer over a bed rising at the law's
    # rate w for its slope from the drop (0.5 s) on: u = s (h - z_f), so u is 10 % of the surface's
    # at z_f + 0.1 (H - z_f), which rises at 0.9 w
    sys.path.insert(0, str(Path(__file__).parents[1] / "dem" / "analysis"))
    from test_erosion_front import D, _layer

    from dem.simulation.scene import Scene

    slopes = [0.0, 5.0, 10.0]
    for k, slope in enumerate(slopes):
        job = tmp_path / "jobs" / f"job{k}"
        (job / "run").mkdir(parents=True)
        scene = Scene.from_dict({"name": "synthetic", "channel": {"slope": slope, "fill_height": 12,
                                                                  "base": "rough"},
                                 "walls": {"side_walls": False}})
        (job / "scene.toml").write_text(scene.to_toml())
        (job / "job.json").write_text(json.dumps({"status": "done"}))
        (job / "run" / "run.json").write_text(json.dumps(
            {"phases": {"settle": {"time": 0.15}, "tilt": {"time": 0.05}, "launch": {"time": 0.3}}}))
        w = float(_rises(v_d=0.05, slopes=[slope])[0])

        def profile(h, t, w=w):
            return 0.05 / (12 * D) * np.clip(h - w * (t - 0.5), 0.0, None)

        _layer(job / "run" / "particles.h5", 0.0, depth_d=12.0, frames=60, dt=0.005, t0=0.5, profile=profile)
    out = deposition_rate_from_campaign(tmp_path, progress=lambda m: None)
    assert not out["left_out"]
    assert [j["onset"] for j in out["jobs"]] == pytest.approx([0.5] * 3)
    fit = out["fit"]
    assert fit["deposition_speed"]["value"] == pytest.approx(0.9 * 0.05, rel=0.02)
    assert fit["phi_deg"]["value"] == pytest.approx(PHI, abs=1.0)
    # the command prints the fit and writes the same numbers
    from workflows.cli import main

    assert main(["campaign", "deposition-rate", str(tmp_path)]) == 0
    saved = json.loads((tmp_path / "deposition_rate.json").read_text())
    assert saved["fit"]["deposition_speed"]["value"] == pytest.approx(fit["deposition_speed"]["value"])
    assert main(["campaign", "deposition-rate", str(tmp_path), "--fraction", "2"]) == 2
