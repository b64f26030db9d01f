"""The report's reference-campaign section on a synthetic shipped table of known law."""
from __future__ import annotations

import re

import numpy as np
import pandas as pd

from workflows import reference

WIDTHS = [10.0, 20.0, 40.0, 80.0, 133.33]


def _shipped(tmp_path, law):
    rows = []
    for k, w in enumerate(WIDTHS + [40.0, 40.0]):
        fill, mu = (11.0, 0.3) if k < 5 else ((6.0, 0.3) if k == 5 else (11.0, 0.5))
        row = {"job": f"j{k}", "status": "done", "scene.channel.width": w, "scene.channel.length": 10.0,
               "scene.channel.fill_height": fill, "scene.walls.friction": mu, "scene.particles.diameter": 7.5e-4,
               "h_mean": 12 * 7.5e-4, "Fr": 0.7 + 0.004 * w, "L_v": 20 * 7.5e-4, "L_c": float("nan"),
               "scene.channel.slope": 22.0 + 60.0 / w}
        for r, (r_inf, b) in law.items():
            row[r], row[f"{r}_stderr"] = r_inf + b / w + (0.05 if k >= 5 else 0.0), 0.01
        rows.append(row)
    pd.DataFrame(rows).to_csv(tmp_path / "results.csv", index=False)
    return tmp_path


def test_section_reports_the_law_at_133_d_beside_the_thesis(tmp_path):
    law = {"r_h": (1.3, 1.0), "r_U": (1.5, 2.0), "r_C": (1.1, 0.5)}
    (tmp_path / "data").mkdir()
    data = _shipped(tmp_path / "data", law)
    md = "\n".join(reference.section(tmp_path / "fig", tmp_path, data_dir=data, campaign_widths=[10.0, 16.0]))
    for r, (r_inf, b) in law.items():
        row = next(line for line in md.splitlines() if line.startswith(f"| {r} |"))
        value = float(re.search(r"\| ([0-9.]+) \+- ", row).group(1))
        assert abs(value - (r_inf + b / 133.33)) < 5e-3            # exact data: the law's value
        assert f"| {reference.THESIS[r]} |" in row
        measured, law = re.findall(r"\| ([0-9.]+) \+- ([0-9.e+-]+)", row)[:2]
        assert measured == (f"{r_inf + b / 133.33:.3g}", "0.01")    # the 133 d run's own value and stderr
        assert float(law[0]) == float(measured[0]) and float(law[1]) < 0.01   # the law, tighter
    assert "no plateau" in md and "20 d at 133 d" in md          # L_c is NaN, L_v = 20 d
    assert "8.3 times narrower" in md                            # 133.33 / 16
    assert "| 133.3 | 22.5 |" in md and "| 10 | 28 |" in md       # the measured width table
    assert "extrapolated" not in md                              # 133 d is sampled
    assert "(22.5 to 28.0 deg)" in md and "from 0.74 at 10 d to 1.23 at 133 d" in md
    assert "settled depth" in md and (tmp_path / "fig" / "reference_ratios.png").stat().st_size > 1000
    width_rows = reference.width_series(pd.read_csv(data / "results.csv"))
    assert np.allclose(width_rows["scene.channel.width"], WIDTHS)   # the depth/friction series left out


def test_section_says_when_nothing_is_shipped(tmp_path):
    md = reference.section(tmp_path / "fig", tmp_path, data_dir=tmp_path / "none")
    assert any("No job of the reference campaign" in line for line in md)


def test_profiles_figure_from_shipped_coefficients(tmp_path):
    # one shipped job whose profile is exactly the wall-layer form: the figure is drawn from it
    import json

    from dem.analysis.wall_layer import layer_model

    law = {"r_h": (1.3, 1.0), "r_U": (1.5, 2.0), "r_C": (1.1, 0.5)}
    (tmp_path / "data").mkdir()
    data = _shipped(tmp_path / "data", law)
    d, w = 7.5e-4, 40 * 7.5e-4
    edges = np.linspace(0.0, w, 41)
    prof = {"x": list(0.5 * (edges[1:] + edges[:-1])),
            "U_column": list(layer_model(edges, 0.5, 0.3, 5 * d, w)), "C_column": list(layer_model(edges, 0.6, 0.1, 2 * d, w))}
    fits = {"v": {"f_bulk": 0.5, "a": 0.3, "l": 5 * d}, "c": {"f_bulk": 0.6, "a": 0.1, "l": 2 * d}}
    job = data / "jobs" / "j2"
    job.mkdir(parents=True)
    (job / "coefficients.json").write_text(json.dumps({"profiles": prof, "wall_layer": fits}))
    md = "\n".join(reference.section(tmp_path / "fig", tmp_path, data_dir=data))
    assert "reference_profiles.png" in md
    assert (tmp_path / "fig" / "reference_profiles.png").stat().st_size > 1000


def test_softness_section_reads_the_shipped_series():
    # The shipped softness series: the section's softest-to-stiffest change of each ratio must be
    # that of the jobs' own coefficients.json files (read here without results.csv).
    import json

    jobs = {}
    for job in (reference.SOFTNESS / "jobs").iterdir():
        scene = (job / "scene.toml").read_text()
        modulus = float(re.search(r"(?m)^youngs_modulus = ([0-9.e+]+)", scene).group(1))
        jobs[modulus] = json.loads((job / "coefficients.json").read_text())["coefficients"]
    soft, stiff = jobs[min(jobs)], jobs[max(jobs)]
    text = "\n".join(reference.softness_section(reference.SOFTNESS))
    for r in ("r_h", "r_U", "r_C"):
        shown = float(re.search(rf"{r} ([+-][0-9.]+) \+- ", text.split("From ")[1]).group(1))
        assert abs(shown - (stiff[r]["value"] - soft[r]["value"])) < 6e-4
    assert "| 25 | steady |" in text and "| 1 | not_steady |" in text


def test_section_marks_the_value_at_133_d_as_an_extrapolation_until_133_d_is_shipped(tmp_path):
    table = pd.read_csv(_shipped(tmp_path, {"r_h": (1.3, 1.0), "r_U": (1.5, 2.0), "r_C": (1.1, 0.5)}) / "results.csv")
    table[table["scene.channel.width"] <= 40.0].to_csv(tmp_path / "results.csv", index=False)
    md = "\n".join(reference.section(tmp_path / "fig", tmp_path, data_dir=tmp_path))
    row = next(line for line in md.splitlines() if line.startswith("| r_U |"))
    assert "extrapolated 3.3 x beyond the widest run" in row
    assert "| no run at 133 d |" in row


def test_length_check_compares_the_longer_run_with_its_10_d_twin(tmp_path):
    # a 20 d long run beside the 10 d one at 40 d, 11 d fill, wall friction 0.3: r_U higher by 0.03
    # with standard errors 0.01 each (2.1 combined errors), r_h and r_C equal
    law = {"r_h": (1.3, 1.0), "r_U": (1.5, 2.0), "r_C": (1.1, 0.5)}
    data = _shipped(tmp_path, law)
    df = pd.read_csv(data / "results.csv")
    twin = df[(df["scene.channel.width"] == 40.0) & (df["scene.channel.fill_height"] == 11.0)
              & (df["scene.walls.friction"] == 0.3)].iloc[0].copy()
    twin["job"], twin["scene.channel.length"] = "long", 20.0
    twin["r_U"] += 0.03
    df = pd.concat([df, twin.to_frame().T], ignore_index=True)
    for col in df.columns:
        if col != "job" and col != "status":
            df[col] = pd.to_numeric(df[col])
    md = "\n".join(reference._length_check(df))
    assert "| 40 | 20 |" in md and "| 40 | 10 |" in md
    assert "r_U +0.030 +- 0.014 (2.1 standard errors)" in md
    assert "r_h +0.000 +- 0.014 (0.0 standard errors)" in md
    assert reference._length_check(df[df["job"] != "long"]) == []      # no longer run: no section


def test_depth_law_recovers_a_known_slope_in_h_over_d(tmp_path):
    # three fills at 40 d whose ratios are linear in h/d by construction (r_U = 2 - 0.04 (h/d - 11)),
    # the other two flat: the fit gives back b_h and the value at the 11 d fill's depth
    rows = []
    for k, (fill, h_d) in enumerate(((6.0, 6.5), (11.0, 11.0), (24.0, 23.5))):
        row = {"job": f"j{k}", "status": "done", "scene.channel.width": 40.0, "scene.channel.length": 10.0,
               "scene.channel.fill_height": fill, "scene.walls.friction": 0.3, "scene.particles.diameter": 7.5e-4,
               "h_mean": h_d * 7.5e-4, "Fr": 1.0 + 0.1 * h_d, "scene.channel.slope": 24.0}
        for r, (r_t, b) in {"r_h": (1.1, 0.0), "r_U": (2.0, -0.04), "r_C": (1.2, 0.0)}.items():
            row[r], row[f"{r}_stderr"] = r_t + b * (h_d - 11.0), 0.01
        rows.append(row)
    md = "\n".join(reference._depth_law(pd.DataFrame(rows)))
    assert "at h_t/d = 11 (the width series' depth)" in md
    assert "| r_U | 2 (2 to 2) | -0.04 (-0.04 to -0.04) | 1 |" in md
    assert reference._depth_law(pd.DataFrame(rows[:2])) == []     # two depths: no fit
