"""Campaign files: expansion into scenes, and bad input that ends in one line (no LAMMPS)."""
from __future__ import annotations

import pytest

from dem.simulation.scene import Scene
from workflows.campaign import Campaign, CampaignError, prepare, scene_fields
from workflows.cli import main


def test_grid_and_zip_expand_to_validated_scenes_with_hash_ids(campaign_file, tmp_path):
    grid = Campaign.from_toml(campaign_file('"channel.slope" = [26.0, 28.0]\n"run.seed" = [1, 2, 3]'))
    scenes = grid.scenes()
    assert len(scenes) == 6 and len({s.id for s in scenes}) == 6
    assert {s.channel.slope for s in scenes} == {26.0, 28.0}
    assert all(s.run.flow_time == 0.03 for s in scenes)          # [base] overrides the base file
    zipped = Campaign.from_toml(campaign_file('"channel.slope" = [26.0, 28.0]\n"channel.width" = [6.0, 8.0]',
                                              mode="zip"))
    assert [(s.channel.slope, s.channel.width) for s in zipped.scenes()] == [(26.0, 6.0), (28.0, 8.0)]
    dirs = prepare(zipped, tmp_path / "out")
    for job, scene in zip(dirs, zipped.scenes()):
        assert job.name == scene.id
        assert Scene.from_toml(job / "scene.toml") == scene


@pytest.mark.parametrize("sweep, message", [
    ('"channel.slope" = []', "sweep 'channel.slope' is empty"),
    ('"channel.slop" = [20.0]', "sweep key 'channel.slop' is not a scene field: expected one of name, particles."),
    ("", "[sweep] is empty"),
    ('"channel.slope" = [95.0]', "channel.slope = 95.0 is not allowed"),
])
def test_bad_campaign_is_one_line_error(campaign_file, tmp_path, capsys, sweep, message):
    path = campaign_file(sweep)
    code = main(["campaign", "run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("granflow: error: ") and message in err
    assert not (tmp_path / "out" / "jobs").exists() or not any((tmp_path / "out" / "jobs").iterdir())


def test_zip_needs_equal_lengths_and_fields_are_listed(campaign_file):
    with pytest.raises(CampaignError, match="equal length"):
        Campaign.from_toml(campaign_file('"channel.slope" = [1.0, 2.0]\n"run.seed" = [1]', mode="zip"))
    assert "channel.slope" in scene_fields() and "particles.friction" in scene_fields()


def test_bad_executor_and_missing_campaign_dir(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path)]) == 2
    assert "not a campaign folder" in capsys.readouterr().err


def test_closure_for_other_grains_than_the_case_is_refused(tmp_path):
    from continuum.models.closures import Closure
    from workflows.demo import check_closure_matches_case

    closure = Closure(d=7.5e-4).write_json(tmp_path / "closure.json")     # the continuum side's own writer
    case = tmp_path / "case.toml"
    case.write_text('model = "granular"\n[closure]\nd = 1.0e-3\n')
    with pytest.raises(ValueError) as err:
        check_closure_matches_case(closure, case)
    msg = str(err.value)
    assert "\n" not in msg and "d = 0.00075 m" in msg and "closure.d = 0.001 m" in msg
    case.write_text('model = "granular"\n[closure]\nd = 7.5e-4\n')
    check_closure_matches_case(closure, case)                              # same grains: accepted
