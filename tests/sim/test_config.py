"""Configuration: presets, TOML round trip, and one-line refusals of bad values."""

import pytest

from drumflow.sim import load_config, preset
from drumflow.sim.config import config_from_dict
from drumflow.types import DrumflowError


def test_paper_preset_is_the_papers_drum():
    c = preset("paper")
    assert c.drum.diameter == 0.45 and c.beads.count == 7183
    assert (c.beads.d_min, c.beads.d_max, c.beads.density) == (3.0e-3, 3.6e-3, 2700.0)
    m = c.materials
    assert (m.restitution_bead, m.restitution_wall, m.friction_bead, m.friction_wall) == (0.46, 0.46, 0.4, 0.95)
    assert c.protocol.frames == 400 and c.protocol.transient_turns == 1.0


def test_toml_round_trip(tmp_path):
    c = preset("quick")
    p = tmp_path / "c.toml"
    p.write_text(c.to_toml())
    assert load_config(p) == c


def test_toml_on_top_of_preset(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "quick"\nseed = 5\n[drum]\nrpm = 10.0\n')
    c = load_config(p)
    assert c.seed == 5 and c.drum.rpm == 10.0 and c.beads.count == preset("quick").beads.count


@pytest.mark.parametrize(
    "data, words",
    [
        ({"drum": {"diameter": -1.0}}, ["drum.diameter", "-1.0", "(0, inf)"]),
        ({"drum": {"diameter": 0}}, ["drum.diameter", "(0, inf)"]),
        ({"materials": {"restitution_bead": 1.5}}, ["materials.restitution_bead", "1.5", "[0, 1]"]),
        ({"materials": {"friction_wall": -0.1}}, ["materials.friction_wall", "-0.1", "[0, 10]"]),
        ({"beads": {"count": 100000}}, ["beads.count", "cannot fit"]),
        ({"beads": {"count": 2.5}}, ["beads.count", "wrong type", "int"]),
        ({"solver": {"dt": "fast"}}, ["solver.dt", "wrong type"]),
        ({"solver": {"speed": 1}}, ["solver.speed", "unknown key"]),
        ({"colour": 1}, ["colour", "unknown key"]),
        ({"beads": {"d_min": 4e-3}}, ["beads.d_max", "beads.d_min"]),
        ({"solver": {"order": "random"}}, ["solver.order", "'random'", "'list', 'gravity'"]),
        ({"solver": {"criterion": "force"}}, ["solver.criterion", "'force'", "'impulse', 'velocity'"]),
        ({"solver": {"criterion": 1}}, ["solver.criterion", "wrong type", "str"]),
        ({"solver": {"interleave": 0}}, ["solver.interleave", "[1, 64]"]),
        ({"solver": {"velocity_tolerance": 0.0}}, ["solver.velocity_tolerance", "(0, 1]"]),
    ],
)
def test_bad_values_refused_with_one_line_message(data, words):
    with pytest.raises(DrumflowError) as err:
        config_from_dict(data, preset("paper"))
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_bad_toml_file_named(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[drum\n")
    with pytest.raises(DrumflowError, match="bad.toml"):
        load_config(p)
    with pytest.raises(DrumflowError, match="missing.toml"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(DrumflowError, match="preset"):
        preset("huge")
