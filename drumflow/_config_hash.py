"""Configuration hashes: what makes two runs, or two fields files, the same (docs/formats.md,
"config_hash").

A trajectory's ``config_hash`` is the SHA-256 of its configuration without the keys that never
change results (RESULT_NEUTRAL_KEYS); a fields file's hashes its analysis and closure options and
its members' hashes.  The sweep compares them to keep or remake its files; ``--resume`` to refuse
a changed run.  Pure functions of the configuration: no file is read here.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["RESULT_NEUTRAL_KEYS", "config_hash", "flat_config", "result_config", "sim_config_hash",
           "config_differences", "fields_config_hash", "jsonable"]

RESULT_NEUTRAL_KEYS = ("solver.threads",)  # config keys that never change a run's results


def flat_config(d: dict, prefix: str = "") -> dict:
    """A nested configuration dict as flat dotted keys ({"drum": {"rpm": 6}} -> {"drum.rpm": 6})."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat_config(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _float_keys() -> set:
    """Dotted names of the SimConfig values declared float (an int given for one is the same value)."""
    from dataclasses import fields, is_dataclass

    from .sim import SimConfig

    keys = set()
    for f in fields(SimConfig):
        if f.type in ("float", float):
            keys.add(f.name)
        elif is_dataclass(f.default_factory):
            keys |= {f"{f.name}.{sf.name}" for sf in fields(f.default_factory) if sf.type in ("float", float)}
    return keys


def result_config(config) -> dict:
    """The configuration as flat dotted keys, without RESULT_NEUTRAL_KEYS, floats as floats."""
    if hasattr(config, "to_json"):
        config = config.to_json()
    d = flat_config(json.loads(config) if isinstance(config, str) else dict(config))
    floats = _float_keys()
    for key in RESULT_NEUTRAL_KEYS:
        d.pop(key, None)
    return {k: (float(v) if k in floats and isinstance(v, int) and not isinstance(v, bool) else v)
            for k, v in d.items()}


def sim_config_hash(config) -> str:
    """The ``config_hash`` of a simulation (docs/formats.md): SHA-256 of its configuration's JSON
    (flat dotted keys, sorted, compact) without the keys that do not change results (solver.threads)."""
    return config_hash(result_config(config))


def config_differences(old, new, limit: int = 4) -> str:
    """'key = OLD there, NEW now; ...' for the result-changing keys that differ ('' when none)."""
    a, b = result_config(old), result_config(new)
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k, "absent") != b.get(k, "absent")]
    shown = [f"{k} = {a.get(k, '(absent)')!r} there, {b.get(k, '(absent)')!r} now" for k in keys[:limit]]
    if len(keys) > limit:
        shown.append(f"and {len(keys) - limit} more")
    return "; ".join(shown)


def fields_config_hash(analysis: dict, closure: dict, member_hashes: Sequence) -> str:
    """The ``config_hash`` of a fields file: its analysis and closure options and its members' hashes."""
    return config_hash({"analysis": dict(analysis), "closure": dict(closure), "members": list(member_hashes)})


def jsonable(value):
    """``value`` with numpy arrays, numpy scalars, mappings and tuples made JSON-serialisable."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def config_hash(config) -> str:
    """SHA-256 (hex) of a JSON-able configuration: keys sorted, compact separators.

    The trajectories' and fields files' ``config_hash`` (docs/formats.md); equal
    configurations give equal hashes whatever their key order.
    """
    if isinstance(config, str):
        config = json.loads(config)
    text = json.dumps(jsonable(config), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
