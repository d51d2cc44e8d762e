"""``drumflow config`` and the shipped preset TOML files: current, complete, loading to exactly the preset."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

from drumflow.cli import main
from drumflow.presets import KEYS, SECTIONS, names, render, shipped
from drumflow.sim import load_config, preset
from drumflow.sim.config import SimConfig, config_from_dict
from drumflow.types import DrumflowError

REPO = Path(__file__).resolve().parents[2]


def test_presets_shipped_are_the_dataclass_presets():
    assert names() == ["incline", "paper", "quick", "silo"]
    for name in names():
        text = shipped(name)
        assert text == render(preset(name), name), f"{name}.toml is stale: run python -m drumflow.presets"
        path = REPO / "drumflow" / "presets" / f"{name}.toml"
        assert load_config(path) == preset(name)
        other = "quick" if name == "paper" else "paper"
        assert load_config(path, preset_name=other) == preset(name)  # every key is in the file


def test_pyproject_ships_the_preset_files():
    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]
    found = set()
    for package, patterns in globs.items():
        root = REPO.joinpath(*package.split("."))
        for pattern in patterns:
            found |= {p.relative_to(REPO / "drumflow").as_posix() for p in root.glob(pattern)}
    assert {f"presets/{n}.toml" for n in names()} <= found


def test_config_verb_prints_the_preset_and_a_user_loads_it_back(tmp_path, capsys):
    assert main(["config", "--preset", "paper"]) == 0
    out = capsys.readouterr().out
    assert out == shipped("paper")
    my = tmp_path / "my.toml"
    my.write_text(out.replace("rpm = 6.0", "rpm = 4.0"))
    assert load_config(my) == dataclasses.replace(preset("paper"),
                                                  drum=dataclasses.replace(preset("paper").drum, rpm=4.0))
    assert main(["config", "--preset", "quick", "--rpm", "10", "--frames", "8"]) == 0
    text = capsys.readouterr().out
    (tmp_path / "q.toml").write_text(text)
    cfg = load_config(tmp_path / "q.toml")
    assert (cfg.drum.rpm, cfg.protocol.frames, cfg.beads.count) == (10.0, 8, preset("quick").beads.count)
    assert main(["config", "--config", str(tmp_path / "q.toml")]) == 0  # the file's own preset is kept
    assert capsys.readouterr().out == text


def test_config_verb_refuses_a_bad_value_in_one_line(capsys):
    assert main(["config", "--preset", "quick", "--dt", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "solver.dt = 0.5" in err[0] and "(0, 0.1]" in err[0]


def test_every_key_is_commented_and_no_comment_is_orphan():
    keys = {"gravity", "seed"}
    for section in SECTIONS:
        keys |= {f"{section}.{f.name}" for f in dataclasses.fields(getattr(SimConfig(), section))}
    assert set(KEYS) == keys | {"beads.fill"}  # beads.fill: derived (sets count), not a field
    top = {f.name for f in dataclasses.fields(SimConfig)}
    assert top == set(SECTIONS) | {"gravity", "seed"}


_RANGE = re.compile(r"allowed ([\[(])([-\d.e]+|-inf), ([-\d.e]+|inf)([\])])")


def _set(key, value):
    if "." in key:
        section, sub = key.split(".")
        return {section: {sub: value}}
    return {key: value}


@pytest.mark.parametrize("key", sorted(KEYS))
def test_the_allowed_range_in_the_comment_is_the_one_enforced(key):
    m = _RANGE.search(KEYS[key])
    base = preset("paper")
    if m is None and key == "beads.d_max":  # its range is relative to other keys
        return
    if m is None:  # a key with named choices: each is accepted, anything else refused naming the key
        choices = re.search(r"allowed (.+)$", KEYS[key]).group(1).split(", ")
        values = [{"true": True, "false": False}.get(c, int(c) if c.isdigit() else c) for c in choices]
        assert len(values) >= 2, key
        for value in values:
            config_from_dict(_set(key, value), base)
        with pytest.raises(DrumflowError, match=re.escape(key)):
            config_from_dict(_set(key, 3.5 if isinstance(values[0], bool) else "no such choice"), base)
        if isinstance(values[0], int) and not isinstance(values[0], bool):  # integer choices: a number between
            between = next(v for v in range(min(values), max(values)) if v not in values)
            with pytest.raises(DrumflowError, match=re.escape(key)):
                config_from_dict(_set(key, between), base)
        return
    lo_open, lo, hi, hi_open = m.group(1) == "(", float(m.group(2)), float(m.group(3)), m.group(4) == ")"
    if key == "beads.fill":  # derived from count: read from the config, not its section
        current = base.fill
    else:
        current = getattr(getattr(base, key.split(".")[0]), key.split(".")[1]) if "." in key else getattr(base, key)
    integer = isinstance(current, int)
    outside = []
    if math.isfinite(lo):
        outside.append(lo if lo_open else (lo - 1 if integer else lo - abs(lo) * 1e-9 - 1e-12))
    if math.isfinite(hi):
        outside.append(hi if hi_open else (hi + 1 if integer else hi + abs(hi) * 1e-9 + 1e-12))
    assert outside, key
    for value in outside:
        value = int(value) if integer else float(value)
        with pytest.raises(DrumflowError, match=re.escape(key)):
            config_from_dict(_set(key, value), base)
    if key not in ("beads.count", "beads.d_min", "seed"):  # a closed bound is accepted
        for bound, is_open in ((lo, lo_open), (hi, hi_open)):
            if math.isfinite(bound) and not is_open:
                config_from_dict(_set(key, int(bound) if integer else float(bound)), base)
