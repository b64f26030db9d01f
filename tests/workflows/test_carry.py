"""Carrying a campaign to another machine (``granflow campaign checkpoint | restore``): the shipped
jobs laid out so that ``campaign run`` skips them, and an unfinished job's newest restart packed,
unpacked elsewhere and resumed by real LAMMPS."""
from __future__ import annotations

import json
import tarfile
from pathlib import Path

import pandas as pd
import pytest

from dem.simulation.run import run_scene
from dem.simulation.scene import Scene
from workflows.campaign import Campaign, _select, analysis_key, prepare
from workflows.carry import checkpoint, restore
from workflows.results import results_table

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "data" / "reference-width"


def test_restored_shipped_jobs_are_skipped_by_the_campaign_and_keep_their_coefficients(tmp_path):
    out = tmp_path / "reference-width"
    got = restore(out, shipped=SHIPPED)
    shipped = pd.read_csv(SHIPPED / "results.csv")
    assert sorted(got["shipped"]) == sorted(shipped["job"])
    campaign = Campaign.from_toml(ROOT / "campaigns" / "reference-width.toml")
    dirs = prepare(campaign, out)
    todo, skipped = _select(dirs, analysis_key(campaign.analysis, campaign.verdicts_done), False)
    assert sorted(skipped) == sorted(shipped["job"])
    # what is left to run is what is not shipped (nothing, once the whole campaign is shipped)
    assert len(todo) == len(dirs) - len(skipped)
    # the campaign's own table of the laid-out folder gives the shipped table's ratios
    table = results_table(out).set_index("job")
    for _, row in shipped.iterrows():
        for name in ("r_h", "r_U", "r_C"):
            assert table.loc[row["job"], name] == pytest.approx(row[name], rel=1e-12)
    # a second restore keeps what is there
    assert restore(out, shipped=SHIPPED)["kept"] == sorted(shipped["job"])


def test_checkpoint_carries_an_unfinished_run_that_resumes_elsewhere(tmp_path):
    data = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml").to_dict()
    data["run"].update(flow_time=0.06, restart_interval=0.02, sample_unsteady=True)
    scene = Scene.from_dict(data)
    here = tmp_path / "here"
    job = here / "jobs" / scene.id
    (job).mkdir(parents=True)
    (job / "scene.toml").write_text(scene.to_toml())
    record = run_scene(scene, job / "run", progress=False)
    state = json.loads((job / "run" / "restart" / "state.json").read_text())
    assert state["next"] == "flow"                      # no job.json: unfinished, with a flow restart
    pack = checkpoint(here, tmp_path / "carry" / "here.tar.gz")
    assert list(pack["jobs"]) == [scene.id] and pack["jobs"][scene.id]["next_phase"] == "flow"
    with tarfile.open(tmp_path / "carry" / "here.tar.gz") as tar:
        names = sorted(tar.getnames())
    newest = Path(state["file"]).name
    assert names == sorted([f"jobs/{scene.id}/scene.toml", f"jobs/{scene.id}/run/restart/state.json",
                            f"jobs/{scene.id}/run/restart/{newest}"])   # not the particles, not older restarts
    there = tmp_path / "there"
    assert restore(there, checkpoint_file=tmp_path / "carry" / "here.tar.gz")["resumable"] == [scene.id]
    again = run_scene(scene, there / "jobs" / scene.id / "run", progress=False, resume=True)
    assert any(f"resumed from {there}" in w for w in again.warnings)
    assert again.simulated_time == pytest.approx(record.simulated_time, rel=1e-9)


def test_restore_refuses_a_checkpoint_that_writes_outside_the_jobs(tmp_path):
    evil = tmp_path / "evil.tar.gz"
    (tmp_path / "x").write_text("x")
    with tarfile.open(evil, "w:gz") as tar:
        tar.add(tmp_path / "x", arcname="../outside")
    with pytest.raises(ValueError, match=r"^checkpoint = .* member '\.\./outside' lies outside jobs/<id>/"):
        restore(tmp_path / "camp", checkpoint_file=evil)
    assert not (tmp_path / "outside").exists() and not (tmp_path / "camp").exists()
