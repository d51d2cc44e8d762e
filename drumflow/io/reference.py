"""Reference data that ships with the package (drumflow/data/)."""

from __future__ import annotations

import json
from importlib import resources

__all__ = ["read_seed_spread", "read_block_factors", "read_transient", "read_scatter_floor"]


def _data(name: str) -> dict:
    """The JSON document drumflow/data/<name>; {} when the package ships none."""
    try:
        text = resources.files("drumflow").joinpath(f"data/{name}").read_text(encoding="utf-8")
    except (FileNotFoundError, OSError):
        return {}
    return json.loads(text)


def read_seed_spread() -> dict:
    """Relative packing-to-packing standard deviation per study quantity, measured on the paper drum
    at 6 rpm (drumflow/data/seed_spread.json, written by studies/seed_spread.py); {} when absent."""
    return {k: float(v) for k, v in _data("seed_spread.json").get("relative_sd", {}).items()}


def read_block_factors() -> dict:
    """Per study quantity, the factor (>= 1) by which one run's time-block jackknife error must be scaled to
    cover the packing-to-packing spread: the largest measured on the paper drum at 2, 6 and 15 rpm
    (drumflow/data/seed_spread.json, section block_factor, written by studies/seed_spread.py); {} when absent."""
    return {k: float(v) for k, v in _data("seed_spread.json").get("block_factor", {}).items()}


def read_transient() -> dict:
    """The measured end of the spin-up transient, in drum turns, per rotation speed (rpm -> turns) of
    the paper drum (drumflow/data/transient.json, from studies/transient_study.py); {} when absent."""
    return {float(k): float(v) for k, v in _data("transient.json").get("transient_turns", {}).items()}


def read_scatter_floor() -> dict:
    """The scatter about F and G against the statistics, measured on six packings of the paper drum at
    6 rpm (drumflow/data/scatter_floor.json, from studies/scatter_study.py; the layout of its JSON);
    {} when absent."""
    return _data("scatter_floor.json")
