"""Shipping a campaign's products into the repository, and the shipped data's consistency
with the code: coefficients recomputed from each shipped fields.h5 match its coefficients.json."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd
import pytest

from dem.analysis.fields import FieldMap
from dem.analysis.measures import Coefficients, MeasureSpec, measure
from workflows.campaign import Campaign, run_campaign
from workflows.ship import ship

ROOT = Path(__file__).resolve().parents[2]


def recompute(job: Path) -> tuple[dict, dict]:
    """(shipped values, values measured again from the shipped fields.h5 with the shipped options)."""
    shipped = Coefficients.load(job / "coefficients.json")
    names = {f.name for f in dataclasses.fields(MeasureSpec)}
    spec = MeasureSpec(**{k: tuple(v) if isinstance(v, list) else v
                          for k, v in shipped.parameters.items() if k in names})
    again = measure(FieldMap.load(job / "fields.h5"), spec)
    return shipped.values, again.values


def assert_same(shipped: dict, again: dict) -> None:
    """Every value as shipped, to 1e-9 relative or, for a value with a standard error, to a
    thousandth of that error: the iterative fits (the wall layer's curve_fit stops at its
    default xtol of 1.5e-8 relative) land anywhere within their own tolerance when another CPU's
    BLAS kernels round differently (l_v moved by 1.1e-8 relative between two machines), while
    any change of the code that matters moves a value by far more than 1e-3 of its error."""
    compared = 0
    for name, entry in shipped.items():
        if name not in again or not isinstance(entry, dict) or not isinstance(entry.get("value"), float):
            continue
        err = entry.get("stderr")
        slack = 1e-3 * err if isinstance(err, float) and err > 0.0 else 0.0
        assert again[name]["value"] == pytest.approx(entry["value"], rel=1e-9, abs=max(1e-15, slack)), name
        compared += 1
    assert compared >= 5


def test_ship_copies_products_with_provenance(campaign_file, tmp_path):
    path = campaign_file('"channel.slope" = [28.0, 30.0]')
    out = tmp_path / "campaign"
    run_campaign(Campaign.from_toml(path), out, workers=1, log=lambda m: None)
    dest = tmp_path / "data"
    summary = ship(out, dest, command="granflow campaign ship X --to Y")
    assert len(summary["shipped"]) == 2 and not summary["pending"] and not summary["over_size_limit"]
    for jid in summary["shipped"]:
        job = dest / "jobs" / jid
        assert sorted(p.name for p in job.iterdir()) == sorted(
            ["scene.toml", "job.json", "run.json", "coefficients.json", "fields.h5"])
        assert json.loads((job / "run.json").read_text())["lammps_version"]
        assert_same(*recompute(job))                     # the shipped pair is consistent with the code
    table = pd.read_csv(dest / "results.csv")
    assert sorted(table["job"]) == sorted(summary["shipped"])
    prov = (dest / "PROVENANCE.md").read_text()
    for needle in ("granflow campaign ship X --to Y", "Commit of the shipping code:", "LAMMPS:", "lammps ", "cores",
                   "wall time", "run by commit"):
        assert needle in prov
    # each job names the commit that ran it: this checkout's HEAD, as git itself says
    import subprocess
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    for jid in summary["shipped"]:
        code = json.loads((dest / "jobs" / jid / "job.json").read_text())["code"]
        assert code["commit"] == head and f"`{head[:12]}`" in prov
        # every attempt records the commit it started with (the checkout may move during a job)
        attempts = (out / "jobs" / jid / "attempts.jsonl").read_text().splitlines()
        assert [json.loads(a)["code"]["commit"] for a in attempts] == [head]
    assert not list(dest.rglob("*.tmp*")) and not list(dest.rglob("particles.h5"))


def test_ship_refuses_a_folder_that_is_not_a_campaign(tmp_path):
    with pytest.raises(ValueError, match=r"campaign_dir = .* is not allowed: it holds no campaign.json"):
        ship(tmp_path, tmp_path / "data")


# One job per shipped campaign (its smallest fields.h5: each recompute costs seconds to minutes);
# a job whose verdict is its result (a slope scan's arrested layer) ships no fields to recompute
SHIPPED_JOBS = [min((job for job in folder.glob("*/") if (job / "fields.h5").exists()),
                    key=lambda job: (job / "fields.h5").stat().st_size)
                for folder in sorted((ROOT / "data").glob("*/jobs")) if any(folder.glob("*/fields.h5"))]


@pytest.mark.skipif(not SHIPPED_JOBS, reason="no campaign job shipped yet")
@pytest.mark.parametrize("job", SHIPPED_JOBS, ids=lambda p: f"{p.parents[1].name}/{p.name}")
def test_shipped_jobs_match_the_code(job):
    assert_same(*recompute(job))
