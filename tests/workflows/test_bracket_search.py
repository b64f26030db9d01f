"""The threshold search of a slope scan (workflows/bracket_search.py) against the full grid: it
finds the bracket that running every slope gives (workflows.stop_law.brackets), in fewer runs."""
from __future__ import annotations

import math

import pytest

from tests.workflows.conftest import TINY
from workflows.bracket_search import next_index
from workflows.campaign import Campaign, CampaignError, job_state, run_campaign
from workflows.stop_law import brackets

SLOPES = [15.0, 16.0, 17.0, 18.0, 19.0, 20.0, 21.0]
# long enough for the steady test's verdicts (3 windows of 25 ms): a layer at rest arrests, one on
# a steep slope accelerates; nothing but a steady flow is sampled
RUN = ("run = { settle_time = 0.1, tilt_time = 0.01, flow_time = 0.2, sample_time = 0.02, check_interval = 0.005, "
       "steady_window = 0.025, steady_windows = 3, steady_time_constant = 0.05, sample_unsteady = false }")


def _search(verdict_of, n):
    """Run the search to its end on a group whose run at index i gives verdict_of(i)."""
    verdicts = {}
    while (i := next_index(n, verdicts)) is not None:
        verdicts[i] = verdict_of(i)
    return verdicts


@pytest.mark.parametrize("threshold", range(len(SLOPES) + 1))
def test_search_finds_the_full_grids_bracket_in_log2_runs(threshold):
    # the layer arrests below SLOPES[threshold] and flows from there up (threshold = 0: flows
    # everywhere; 7: arrests everywhere)
    def verdict(i):
        return "arrested" if i < threshold else "steady"

    ran = _search(verdict, len(SLOPES))
    assert len(ran) <= math.ceil(math.log2(len(SLOPES) + 1))           # 3 of 7
    full = brackets([(5.0, s, verdict(i)) for i, s in enumerate(SLOPES)])
    found = brackets([(5.0, SLOPES[i], v) for i, v in ran.items()])
    assert found == full


def test_runs_that_decide_nothing_are_stepped_over_and_the_bracket_is_the_full_grids():
    # decelerating at 18 deg (a layer on the threshold), a failed job at 19: the search runs their
    # neighbours until an arrest and a flow are adjacent in what remains
    verdict = {0: "arrested", 1: "arrested", 2: "arrested", 3: "decelerating", 4: "failed", 5: "steady",
               6: "accelerating"}.__getitem__
    ran = _search(verdict, len(SLOPES))
    full = brackets([(5.0, s, verdict(i)) for i, s in enumerate(SLOPES) if verdict(i) != "failed"])
    found = brackets([(5.0, SLOPES[i], v) for i, v in ran.items() if v != "failed"])
    assert found["brackets"] == full["brackets"] == [(5.0, 17.0, 20.0)]
    assert len(ran) == 5                                                 # 15 and 16 deg left out


def test_an_arrest_above_a_flow_ends_the_search_of_its_group():
    assert next_index(7, {3: "steady", 5: "arrested"}) is None
    assert next_index(7, {}) == 3 and next_index(7, {3: "arrested"}) == 5 and next_index(7, {3: "steady"}) == 1


@pytest.mark.parametrize("head, message", [
    ('search = "channel.fill_height"', r"^campaign\.search = 'channel\.fill_height' is not allowed: expected a field "
                                       r"of \[sweep\] \(channel\.slope\) in a grid campaign$"),
    ('search = "channel.slope"\nmode = "zip"', r"^campaign\.search = 'channel\.slope' is not allowed: expected a "
                                               r"field of \[sweep\]"),
    ('search = "channel.slope"\nverdicts_done = ["accelerating"]', r"needs 'arrested' in campaign\.verdicts_done"),
])
def test_bad_search_is_refused_in_one_line(tmp_path, head, message):
    path = tmp_path / "c.toml"
    path.write_text(f'[campaign]\nname = "t"\nbase = "{TINY}"\n{head}\n\n[sweep]\n"channel.slope" = [20.0, 25.0]\n')
    with pytest.raises(CampaignError, match=message):
        Campaign.from_toml(path)


def test_a_real_campaign_runs_the_bisections_jobs_only(tmp_path):
    # real LAMMPS on the tiny chute: at 0 deg the layer arrests, at 40 deg it accelerates; the
    # engine runs the middle slope first and then what its verdict leaves open
    path = tmp_path / "c.toml"
    path.write_text(f'[campaign]\nname = "t"\nbase = "{TINY}"\nmode = "grid"\nsearch = "channel.slope"\n'
                    'verdicts_done = ["arrested", "accelerating", "decelerating", "not_steady"]\n\n'
                    f"[base]\n{RUN}\n\n[sweep]\n" + '"channel.slope" = [0.0, 12.0, 40.0]\n\n[analysis]\nblocks = 2\n')
    campaign = Campaign.from_toml(path)
    logged = []
    run = run_campaign(campaign, tmp_path / "out", workers=1, log=logged.append)
    jobs = [tmp_path / "out" / "jobs" / s.id for s in campaign.scenes()]
    states = [job_state(j) for j in jobs]
    assert run.failed == {}
    # replay: the jobs that ran are exactly those the search picks given the verdicts they got
    got = {i: st.get("verdict") for i, st in enumerate(states) if st["status"] == "done"}
    replay = _search(got.__getitem__, 3)
    assert replay == got and 1 in got                                    # the middle slope first
    assert sum(st["status"] == "pending" for st in states) == 3 - len(got)
    assert any(f"{3 - len(got)} job(s) left out" in m for m in logged)
