"""Scene validation, TOML round trip, hash id, and the one-line errors of bad input."""
from pathlib import Path

import pytest

from dem.simulation import preflight
from dem.simulation.scene import Scene, SceneError

ROOT = Path(__file__).resolve().parents[3]


def scene(**sections) -> Scene:
    return Scene.from_dict(sections)


def test_defaults_and_id_are_stable():
    a, b = Scene(), Scene.from_dict({})
    assert a == b and a.id == b.id and len(a.id) == 12


def test_toml_round_trip_keeps_id(tmp_path):
    s = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml")
    path = tmp_path / "s.toml"
    path.write_text(s.to_toml())
    assert Scene.from_toml(path) == s
    assert Scene.from_json(s.to_json()).id == s.id


def test_changed_parameter_changes_id():
    assert scene(channel={"slope": 25.0}).id != scene(channel={"slope": 24.0}).id


def test_scene_is_frozen():
    with pytest.raises(Exception):
        Scene().name = "x"


def test_integers_accepted_for_floats():
    assert scene(channel={"width": 20}).channel.width == 20.0


@pytest.mark.parametrize("sections, field", [
    ({"channel": {"weir_height": 20.0, "fill_height": 18.0}}, "channel.weir_height"),
    ({"channel": {"width": 2.5}}, "channel.width"),
    ({"particles": {"restitution": 0.0}}, "particles.restitution"),
    ({"particles": {"restitution": 1.2}}, "particles.restitution"),
    ({"walls": {"restitution": -0.1}}, "walls.restitution"),
    ({"particles": {"friction": -0.1}}, "particles.friction"),
    ({"walls": {"friction": -1.0}}, "walls.friction"),
    ({"channel": {"slope": 90.0}}, "channel.slope"),
    ({"channel": {"slope": -1.0}}, "channel.slope"),
    ({"channel": {"box_height": 10.0, "fill_height": 18.0}}, "channel.box_height"),
    ({"run": {"timestep": 1e-3}}, "run.timestep"),
    ({"run": {"timestep_fraction": 0.5}}, "run.timestep_fraction"),
    ({"channel": {"base": "bumpy"}}, "channel.base"),
    ({"particles": {"poisson_ratio": 0.5}}, "particles.poisson_ratio"),
    ({"channel": {"widht": 20.0}}, "widht"),
    ({"run": {"seed": "one"}}, "run.seed"),
])
def test_bad_input_is_a_one_line_scene_error(sections, field):
    with pytest.raises(SceneError) as info:
        Scene.from_dict(sections)
    message = str(info.value)
    assert field in message and "\n" not in message


def test_bad_toml_is_a_scene_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("name = \n")
    with pytest.raises(SceneError):
        Scene.from_toml(path)


def test_too_soft_and_too_stiff_are_refused_before_lammps():
    with pytest.raises(SceneError, match="too soft"):
        preflight.check(scene(particles={"youngs_modulus": 50.0}, walls={"youngs_modulus": 50.0}))
    with pytest.raises(SceneError, match="run.max_steps"):
        preflight.check(scene(particles={"youngs_modulus": 1e11}, walls={"youngs_modulus": 1e11}))


def test_restitution_extremes_warn():
    assert any("nearly elastic" in w for w in preflight.warnings(scene(particles={"restitution": 1.0})))
    assert any("very low" in w for w in preflight.warnings(scene(particles={"restitution": 0.05})))


def test_particle_count_matches_fill_height():
    s = Scene()
    # 20 d x 20 d x 18 d at packing 0.58: about 8,000 grains (model-notes).
    assert 7500 < s.n_free < 8500


@pytest.mark.parametrize("path", sorted((ROOT / "scenes").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_scenes_are_valid(path):
    preflight.check(Scene.from_toml(path))


def test_cli_reports_bad_scene_in_one_line(tmp_path, capsys):
    from workflows.cli import main
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[channel]\nwidth = 2\n')
    assert main(["dem", "input", str(bad)]) == 2
    assert main(["dem", "run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["granflow: error: channel.width = 2.0 is not allowed: expected >= 3 diameters"] * 2
    assert not (tmp_path / "out").exists()


def test_a_collapse_column_is_checked_and_kept_out_of_the_id_while_off():
    plain = Scene.from_dict({})
    assert "column_length" not in plain.to_dict()["channel"] and plain.column_span is None
    col = Scene.from_dict({"channel": {"length": 40, "fill_height": 12, "column_length": 10, "column_bed": 4}})
    y0, y1, z_cut = col.column_span
    assert (y0 + y1) / 2 == pytest.approx(col.length_m / 2) and y1 - y0 == pytest.approx(10 * col.d)
    assert z_cut == pytest.approx(col.base_top + 4 * col.d)
    for change, field in (({"column_length": 30}, "channel.column_length"),
                          ({"column_bed": 11}, "channel.column_bed"),
                          ({"column_length": 0, "column_bed": 4}, "channel.column_bed"),
                          ({"weir_height": 2}, "channel.column_length")):
        with pytest.raises(SceneError, match=field.replace(".", r"\.")):
            Scene.from_dict({"channel": {"length": 40, "fill_height": 12, "column_length": 10, "column_bed": 4,
                                         **change}})
