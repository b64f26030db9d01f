"""``granflow dem render``: the plane cuts are the exact sphere sections, the picture is written,
bad choices are one-line errors."""
from __future__ import annotations

import numpy as np
import pytest

from dem.analysis.commands import analyze
from dem.analysis.fields import BinSpec
from dem.analysis.render import _cut_discs
from workflows.cli import main

D = 1.0e-3


def test_plane_cuts_are_exact_sections_with_periodic_wrap():
    # A sphere of radius r whose centre is s from a plane shows a disc of radius sqrt(r^2 - s^2).
    r = np.array([1.0, 1.0, 0.5, 0.5])
    centre = np.array([0.3, 2.5, 9.8, 5.0])
    idx, a = _cut_discs(centre, 0.0, r, period=10.0)  # 9.8 is 0.2 from the plane through the wrap
    assert list(idx) == [0, 2]
    np.testing.assert_allclose(a, [np.sqrt(1 - 0.09), np.sqrt(0.25 - 0.04)], rtol=1e-14)
    idx, _ = _cut_discs(centre, 0.0, r)  # no period: 9.8 is far away
    assert list(idx) == [0]


@pytest.fixture
def analysed(tmp_path, synth):
    system = synth.make(n_x=6, n_y=8, heights=[5] * 6,
                        velocity=lambda x, z: (0.0, 0.2 * z / (5 * D), 0.0))
    synth.write(tmp_path / "particles.h5", system, n_frames=4, noise=0.005)
    analyze(tmp_path, tmp_path, bin_spec=BinSpec(n_blocks=2), figures=False)
    return tmp_path


def test_render_writes_the_picture(analysed, capsys):
    assert main(["dem", "render", str(analysed), "--frame", "-2", "--section-y", "3"]) == 0
    png = analysed / "grains.png"
    assert png.stat().st_size > 10_000 and f"wrote {png}" in capsys.readouterr().out
    assert not list(analysed.glob("*.tmp*"))


@pytest.mark.parametrize("args, message", [
    (["--frame", "9"], "--frame: 9 is outside the file's 4 frames"),
    (["--wall-offset", "7"], "--wall-offset: 7 d is outside the channel"),
    (["--section-y", "-1"], "--section-y: -1"),
    (["--analysis", "/nonexistent"], "run `granflow dem analyze"),
])
def test_render_bad_choices_are_one_line(analysed, capsys, args, message):
    assert main(["dem", "render", str(analysed)] + args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("granflow: error:") and message in err and "\n" not in err
