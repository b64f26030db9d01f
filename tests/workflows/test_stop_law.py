"""The stop law of thin layers (workflows/stop_law.py) against synthetic slope scans drawn from
a known law: brackets, the fit, its intervals' coverage, refusals."""
import math

import numpy as np
import pandas as pd
import pytest

from workflows.stop_law import brackets, fit_stop_law, stop_law, stop_law_from_results

# the law the continuum's hysteresis case uses: phi 20, phi_start 25 deg, L 2 grains
TRUE = {"mu_1": math.sin(math.radians(20.0)), "mu_2": math.sin(math.radians(25.0)), "L": 2.0}
DEPTHS = np.array([2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0])


def scan(seed, spacing=0.5, noise=0.15):
    """Each depth's bracket: the cell of a slope grid (spacing deg, random offset) holding its
    stop slope, which scatters by `noise` deg from run to run as a DEM's would."""
    rng = np.random.default_rng(seed)
    theta = np.degrees(np.arctan(stop_law(DEPTHS, TRUE["mu_1"], TRUE["mu_2"], TRUE["L"])))
    theta = theta + rng.normal(0.0, noise, DEPTHS.size)
    offset = rng.uniform(0.0, spacing, DEPTHS.size)
    lo = np.floor((theta - offset) / spacing) * spacing + offset
    return lo, lo + spacing


def test_exact_brackets_recover_the_law_and_the_case_parameters():
    # brackets 0.02 deg wide around the exact stop slopes: the fit is the law
    theta = np.degrees(np.arctan(stop_law(DEPTHS, TRUE["mu_1"], TRUE["mu_2"], TRUE["L"])))
    fit = fit_stop_law(DEPTHS, theta - 0.01, theta + 0.01)
    for k, v in TRUE.items():
        assert fit["parameters"][k]["value"] == pytest.approx(v, rel=2e-3)
    m = fit["model_parameters"]
    assert m["phi_deg"]["value"] == pytest.approx(20.0, abs=0.05)
    assert m["phi_start_deg"]["value"] == pytest.approx(25.0, abs=0.1)
    assert m["stop_depth_d"]["value"] == pytest.approx(2.0, rel=2e-3)
    assert fit["dof"] == DEPTHS.size - 3


def test_intervals_cover_the_truth_over_100_synthetic_scans():
    # measured: mu_1 0.94, mu_2 0.97, L 0.97 (0.5 deg grid, 0.15 deg scatter); linearised
    # intervals gave mu_2 0.87-0.92 (docs/granular-model.md)
    hits = {k: 0 for k in TRUE}
    for seed in range(100):
        lo, hi = scan(seed)
        fit = fit_stop_law(DEPTHS, lo, hi)
        for k, v in TRUE.items():
            a, b = fit["parameters"][k]["interval"]
            hits[k] += a <= v <= b
    assert all(90 <= n for n in hits.values()), hits


def test_brackets_from_verdicts_and_undecided_runs():
    runs = [(4.0, 21.0, "arrested"), (4.0, 23.0, "arrested"), (4.0, 25.0, "steady"), (4.0, 27.0, "accelerating"),
            (8.0, 21.0, "arrested"), (8.0, 23.0, "decelerating"), (8.0, 25.0, "flowing"),
            (16.0, 25.0, "steady")]
    b = brackets(runs)
    assert b["brackets"] == [(4.0, 23.0, 25.0), (8.0, 21.0, 25.0)]
    assert b["undecided"] == 1
    assert b["unbracketed"] == {16.0: "no arrested run at this depth"}


def test_crossed_brackets_are_refused_naming_the_depth():
    with pytest.raises(ValueError, match=r"^depth 4 d: the layer arrested at 25 deg but flowed at 23 deg"):
        brackets([(4.0, 23.0, "steady"), (4.0, 25.0, "arrested")])


def test_too_few_depths_and_bad_inputs_are_refused():
    with pytest.raises(ValueError, match=r"^3 bracketed depth\(s\) is not enough"):
        fit_stop_law([2.0, 4.0, 8.0], [22.0, 21.0, 20.0], [23.0, 22.0, 21.0])
    with pytest.raises(ValueError, match=r"^slope = 95.0 deg is not allowed"):
        brackets([(4.0, 95.0, "steady")])
    with pytest.raises(ValueError, match=r"^fill_height = -1.0 d is not allowed"):
        brackets([(-1.0, 22.0, "steady")])


def test_from_a_results_table():
    rows = []
    theta = np.degrees(np.arctan(stop_law(DEPTHS, TRUE["mu_1"], TRUE["mu_2"], TRUE["L"])))
    for depth, th in zip(DEPTHS, theta):
        for slope in np.arange(18.0, 27.0, 0.5):
            # an arrested run is listed as failed by `campaign run` (nothing to sample), with its verdict
            arrested = slope < th
            rows.append({"status": "failed" if arrested else "done", "scene.channel.fill_height": depth,
                         "scene.channel.slope": slope, "verdict": "arrested" if arrested else "steady"})
    rows.append({"status": "failed", "scene.channel.fill_height": 5.0, "scene.channel.slope": 22.0, "verdict": None})
    fit = stop_law_from_results(pd.DataFrame(rows))
    assert fit["model_parameters"]["phi_deg"]["interval"][0] <= 20.0 <= fit["model_parameters"]["phi_deg"]["interval"][1]
    assert fit["undecided_runs"] == 0
    assert fit["jobs_without_verdict"] == 1


def test_cli_fits_a_campaign_folder_and_writes_stop_law_json(tmp_path, capsys):
    import json

    import h5py

    from workflows.cli import main

    theta = np.degrees(np.arctan(stop_law(DEPTHS, TRUE["mu_1"], TRUE["mu_2"], TRUE["L"])))
    rows = [(d, s, "arrested" if s < th else "steady") for d, th in zip(DEPTHS, theta)
            for s in np.arange(18.0, 27.0, 0.5)]
    # a campaign folder's results.h5, in the format workflows.results writes and reads
    cols = ["status", "verdict", "scene.channel.fill_height", "scene.channel.slope"]
    with h5py.File(tmp_path / "results.h5", "w") as f:
        f.attrs["format"] = "granflow.results/1"
        f.attrs["columns"] = json.dumps(cols)
        f["status"] = np.array(["failed" if r[2] == "arrested" else "done" for r in rows], dtype=h5py.string_dtype())
        f["verdict"] = np.array([r[2] for r in rows], dtype=h5py.string_dtype())
        f["scene.channel.fill_height"] = np.array([r[0] for r in rows])
        f["scene.channel.slope"] = np.array([r[1] for r in rows])
    assert main(["campaign", "stop-law", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("phi_deg: ")
    fit = json.loads((tmp_path / "stop_law.json").read_text())
    lo, hi = fit["model_parameters"]["phi_start_deg"]["interval"]
    assert lo <= 25.0 <= hi


def test_cli_refuses_a_folder_without_results(tmp_path, capsys):
    from workflows.cli import main

    assert main(["campaign", "stop-law", str(tmp_path)]) == 2
    assert "granflow: error:" in capsys.readouterr().err


def test_the_shipped_scan_expands_to_wall_less_layers_launched_above_every_slope():
    from pathlib import Path

    from workflows.campaign import Campaign

    scenes = Campaign.from_toml(Path(__file__).resolve().parents[2] / "campaigns" / "stop-law.toml").scenes()
    assert len(scenes) == 40                  # 4 depths x 10 slopes (12-21 deg)
    assert all(not s.walls.side_walls and s.run.start_slope > s.channel.slope for s in scenes)
    assert sorted({s.channel.fill_height for s in scenes}) == [3.0, 5.0, 8.0, 14.0]


def test_sanity_the_thick_layer_scan_keeps_the_protocol_but_the_flow_time_and_adds_deeper_layers():
    """campaigns/stop-law-thick.toml runs into the same folder as stop-law.toml: the same
    wall-less chute, launch and steady test, a longer flow time, and depths beyond the first scan's."""
    from pathlib import Path

    from workflows.campaign import Campaign

    folder = Path(__file__).resolve().parents[2] / "campaigns"
    thin = Campaign.from_toml(folder / "stop-law.toml").scenes()
    thick = Campaign.from_toml(folder / "stop-law-thick.toml").scenes()
    assert len(thick) == 14                   # 2 depths x 7 slopes (10-16 deg)
    assert sorted({s.channel.fill_height for s in thick}) == [20.0, 30.0]
    assert all(not s.walls.side_walls and s.run.start_slope > s.channel.slope for s in thick)
    assert {s.run.flow_time for s in thick} == {8.0} and {s.run.flow_time for s in thin} == {4.0}
    same = ("start_slope", "start_time", "steady_window", "steady_windows", "steady_time_constant")
    assert {tuple(getattr(s.run, k) for k in same) for s in thin + thick} == {(30.0, 0.5, 0.5, 3, 1.0)}
    assert not {s.channel.fill_height for s in thin} & {s.channel.fill_height for s in thick}


def test_two_shipped_tables_fit_as_one_scan(tmp_path, capsys):
    # a synthetic scan split over two shipped folders (results.csv), one job in both: the fit of
    # the two together is the fit of the whole table, the shared job counted once
    from workflows.cli import main
    from workflows.stop_law import stop_law_from_folders

    theta = np.degrees(np.arctan(stop_law(DEPTHS, TRUE["mu_1"], TRUE["mu_2"], TRUE["L"])))
    rows = []
    for depth, th in zip(DEPTHS, theta):
        for slope in np.arange(18.0, 27.0, 0.5):
            rows.append({"job": f"h{depth:g}-s{slope:g}", "status": "done", "scene.channel.fill_height": depth,
                         "scene.channel.slope": slope, "verdict": "arrested" if slope < th else "steady"})
    whole = pd.DataFrame(rows)
    deep = whole["scene.channel.fill_height"] >= np.median(DEPTHS)
    for name, part in (("scan", whole[~deep | (whole.index == whole.index[deep][0])]), ("thick", whole[deep])):
        (tmp_path / name).mkdir()
        part.to_csv(tmp_path / name / "results.csv", index=False)
    both = stop_law_from_folders([tmp_path / "scan", tmp_path / "thick"])
    alone = stop_law_from_results(whole)
    assert both["depth_d"] == alone["depth_d"]
    assert both["parameters"]["L"]["value"] == alone["parameters"]["L"]["value"]
    assert main(["campaign", "stop-law", str(tmp_path / "scan"), str(tmp_path / "thick")]) == 0
    assert (tmp_path / "scan" / "stop_law.json").is_file()
    assert main(["campaign", "stop-law", str(tmp_path / "scan"), str(tmp_path / "none")]) == 2
    assert "has neither results.h5 nor results.csv" in capsys.readouterr().err
