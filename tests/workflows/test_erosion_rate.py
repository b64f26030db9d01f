"""The erosion law's fit: known lines recovered, and its intervals' coverage on synthetic scans."""
from __future__ import annotations

import math

import numpy as np
import pytest

from workflows.erosion_rate import fit_erosion_law

SLOPES = [26.0, 28.0, 30.0, 32.0, 34.0]
V_E = 0.4                                  # m/s
PHI_START = 25.0                           # deg
SIN_S = math.sin(math.atan(math.sin(math.radians(PHI_START))))   # the model's surface angle at rest


def _rates(v_e=V_E, sin_s=SIN_S, slopes=SLOPES):
    return v_e * (np.sin(np.radians(slopes)) - sin_s)


def test_an_exact_line_gives_back_its_rate_and_angle():
    y = _rates()
    # a tiny scatter keeps the reduced chi^2 (and the intervals) finite
    y = y + 1e-9 * np.array([1, -1, 1, -1, 1])
    fit = fit_erosion_law(SLOPES, y, np.full(5, 1e-3))
    assert fit["erosion_speed"]["value"] == pytest.approx(V_E, rel=1e-6)
    assert fit["phi_start_deg"]["value"] == pytest.approx(PHI_START, abs=1e-5)
    assert fit["theta_s_deg"]["value"] == pytest.approx(math.degrees(math.asin(SIN_S)), abs=1e-5)
    assert fit["dof"] == 3


def test_the_intervals_cover_the_truth_at_their_level():
    # scans drawn from the law, errors 10 to 30 % of the smallest rate, uneven across slopes
    rng = np.random.default_rng(20261222)
    truth = _rates()
    sig = np.array([0.3, 0.2, 0.2, 0.15, 0.1]) * truth[0]
    hits = {"v_e": 0, "sin_s": 0, "phi_start": 0}
    trials = 400
    for _ in range(trials):
        fit = fit_erosion_law(SLOPES, truth + sig * rng.standard_normal(5), sig)
        lo, hi = fit["erosion_speed"]["interval"]
        hits["v_e"] += lo <= V_E <= hi
        iv = fit["sin_theta_s"]["interval"]
        hits["sin_s"] += iv is not None and iv[0] <= SIN_S <= iv[1]
        iv = fit["phi_start_deg"]["interval"]
        hits["phi_start"] += iv is not None and None not in iv and iv[0] <= PHI_START <= iv[1]
    for key, n in hits.items():
        assert 0.92 <= n / trials <= 0.98, (key, n / trials)


def test_a_flat_line_does_not_pretend_to_place_its_zero():
    # rates that do not grow with the slope: v_e indistinguishable from 0, no angle
    fit = fit_erosion_law(SLOPES, [0.05, 0.04, 0.06, 0.05, 0.045], np.full(5, 0.01))
    assert fit["sin_theta_s"]["interval"] is None
    assert "do not determine" in fit["phi_start_deg"]["reason"]


def test_too_few_slopes_or_a_zero_error_are_refused():
    with pytest.raises(ValueError, match="3 or more slopes"):
        fit_erosion_law([26, 28], [0.01, 0.02], [1e-3, 1e-3])
    with pytest.raises(ValueError, match="error > 0"):
        fit_erosion_law([26, 28, 30], [0.01, 0.02, 0.03], [1e-3, 0.0, 1e-3])


def test_a_campaign_folder_of_known_fronts_gives_back_the_law(tmp_path):
    # three jobs laid out as `campaign run` leaves them (scene.toml, job.json, run/particles.h5),
    # their fronts descending at the law's rate for their slopes (synthetic frames)
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "dem" / "analysis"))
    from test_erosion_front import _layer

    from dem.simulation.scene import Scene
    from workflows.erosion_rate import erosion_rate_from_campaign

    slopes = [27.0, 30.0, 33.0]
    for k, slope in enumerate(slopes):
        job = tmp_path / "jobs" / f"job{k}"
        (job / "run").mkdir(parents=True)
        scene = Scene.from_dict({"name": "synthetic", "channel": {"slope": slope, "fill_height": 20,
                                                                  "base": "rough"},
                                 "walls": {"side_walls": False}})
        (job / "scene.toml").write_text(scene.to_toml())
        (job / "job.json").write_text(json.dumps({"status": "done"}))
        rate = float(_rates(slopes=[slope])[0])
        _layer(job / "run" / "particles.h5", rate, noise=1e-4, seed=k, frames=80)
    out = erosion_rate_from_campaign(tmp_path, progress=lambda m: None)
    assert not out["left_out"]
    fit = out["fit"]
    assert fit["erosion_speed"]["value"] == pytest.approx(V_E, rel=0.05)
    assert fit["phi_start_deg"]["value"] == pytest.approx(PHI_START, abs=0.5)
    lo, hi = fit["erosion_speed"]["interval"]
    assert lo <= V_E <= hi


def test_a_layer_whose_base_parts_from_a_resting_control_bounds_the_front_from_below(tmp_path):
    # the tilt starts at 0.18 s; frames from 0.1824 s every 0.5 ms. Both layers shear alike at
    # first (the tilt's elastic transient, 0.02 sqrt(g d) near the base); the control (20 deg) then
    # decays to rest in a few ms, the failing layer (30 deg) accelerates from 0.1849 s on: its base
    # band parts from the control's (1.5 times) at the first frame after 0.1849 s where the ratio
    # holds, so the front reached the base within 5 ms of the tilt's start
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "dem" / "analysis"))
    from test_erosion_front import D, G, _layer

    from dem.simulation.scene import Scene
    from workflows.erosion_rate import erosion_rate_from_campaign, erosion_speed_bound

    scale = 0.02 * math.sqrt(G * D) / (2.0 * D)       # 0.02 sqrt(g d) at 2 d above the base

    def control(h, t):
        return scale * h * math.exp(-max(t - 0.1824, 0.0) / 0.003)

    def failing(h, t):
        return scale * h * (1.0 + 300.0 * max(t - 0.1849, 0.0))

    for name, slope, profile in (("control", 20.0, control), ("failing", 30.0, failing)):
        job = tmp_path / "jobs" / name
        (job / "run").mkdir(parents=True)
        scene = Scene.from_dict({"name": "synthetic", "channel": {"slope": slope, "fill_height": 20, "base": "rough"},
                                 "walls": {"side_walls": False}})
        (job / "scene.toml").write_text(scene.to_toml())
        (job / "job.json").write_text(json.dumps({"status": "done"}))
        (job / "run" / "run.json").write_text(json.dumps({"phases": {"settle": {"time": 0.18}}}))
        _layer(job / "run" / "particles.h5", 0.0, frames=40, dt=0.0005, t0=0.1824, profile=profile)
    out = erosion_rate_from_campaign(tmp_path, progress=lambda m: None)
    by = {j["job"]: j for j in out["jobs"]}
    assert by["control"].get("base_comes_to_rest") and "base_failed" not in by["control"]
    failed = by["failing"]["base_failed"]
    assert failed["control"] == "control"
    # the base band (1-3 d, mean 2 d: u = scale 2 d (1 + 300 (t - 0.1849))) against the control's
    # (scale 2 d exp(-(t - 0.1824)/0.003)): 1.5 times it from t = 0.1854 s on (the first frame there)
    assert 0.1849 < failed["time"] <= 0.1859
    depth_above = (20.0 - 3.0) * D
    assert failed["front_speed_lower_bound"] == pytest.approx(depth_above / (failed["time"] - 0.18), rel=0.05)
    assert out["front_speed_lower_bound"] == failed["front_speed_lower_bound"]
    # the law's rate at 30 deg with phi_start = 25 deg: (sin 30 - 0.3893) = 0.1107 of v_e
    assert erosion_speed_bound(1.0, 30.0, 25.0) == pytest.approx(1.0 / (0.5 - SIN_S), rel=1e-9)
    assert erosion_speed_bound(1.0, 20.0, 25.0) is None
