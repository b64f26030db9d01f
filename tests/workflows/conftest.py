"""Helpers for the workflow tests: tiny real campaigns (LAMMPS runs of a few seconds)."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "scenes" / "tiny-chute.toml"
# Short phases: a tiny chute samples a few frames whether or not it is steady.
TINY_RUN = ("run = { settle_time = 0.1, tilt_time = 0.01, flow_time = 0.03, sample_time = 0.02, "
            "check_interval = 0.005, steady_window = 0.025, sample_unsteady = true }")


def write_campaign(path: Path, sweep: str, *, extra_base: str = "", name: str = "t", mode: str = "grid") -> Path:
    path.write_text(f'[campaign]\nname = "{name}"\nbase = "{TINY}"\nmode = "{mode}"\n\n'
                    f"[base]\n{TINY_RUN}\n{extra_base}\n\n[sweep]\n{sweep}\n\n[analysis]\nblocks = 2\n")
    return path


@pytest.fixture
def campaign_file(tmp_path):
    return lambda sweep, **kw: write_campaign(tmp_path / "c.toml", sweep, **kw)
