"""The H5MD layout drumflow writes and reads: group names, version, drum attributes, attribute encoding.

Part of drumflow.io.h5md (its docstring describes the layout; docs/formats.md, section 3)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from ..._version import __version__
from ...types import Drum
from .._common import (
    fail,
)

H5MD_VERSION = (1, 1)
PARTICLES = "/particles/beads"
DRUM_GROUP = "/parameters/drum"
GEOMETRY_GROUP = "/parameters/geometry"  # extension: a silo's or incline's walls (attrs kind, json)
STEP_MEAN_VELOCITY = "velocity_step_mean"  # extension: displacement over the frame's last step / dt
CONTACT_STRESS = "contact_stress"  # extension: each bead's share of sum f (x) l, mean over the frame's steps
WALL_FORCE = "/observables/wall_force"  # extension: the beads' force on the drum wall, same mean
WALL_TORQUE = "/observables/wall_torque"  # extension: their torque on it about the drum centre
VELOCITIES = {"end": "velocity", "step_mean": STEP_MEAN_VELOCITY}  # read_trajectory(velocity=...)
CHECKPOINT = "/checkpoint"
_STEP_FILL = -1
_DRUM_KEYS = ("radius", "center", "omega", "gravity")


def _version() -> str:
    return str(__version__)


def _frames_per_chunk(n: int, ncomp: int) -> int:
    """Frames per HDF5 chunk: about 1 MiB per chunk, at least one frame (ncomp values per bead)."""
    per_frame = max(1, n * ncomp * 8)
    return int(max(1, min(64, (1 << 20) // per_frame)))


def _check_json(config_json, where) -> str:
    if config_json is None:
        return "{}"
    if not isinstance(config_json, str):
        raise fail(where, "config_json must be a JSON string")
    try:
        json.loads(config_json)
    except ValueError as exc:
        raise fail(where, f"config_json is not valid JSON ({exc})") from None
    return config_json


def _drum_attrs(drum: Drum) -> dict[str, Any]:
    return {
        "radius": float(drum.radius),
        "center": np.asarray(drum.center, dtype=np.float64).reshape(2),
        "omega": float(drum.omega),
        "gravity": np.asarray(drum.gravity, dtype=np.float64).reshape(2),
    }


def _same_drum(a: Drum, b: Drum) -> bool:
    va = np.r_[a.radius, a.center, a.omega, a.gravity].astype(float)
    vb = np.r_[b.radius, b.center, b.omega, b.gravity].astype(float)
    return bool(np.allclose(va, vb, rtol=1e-12, atol=0.0))



def _attr_value(value):
    """An HDF5-native attribute value, or None when it must go through JSON."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)) and -(2**63) <= int(value) < 2**63:
        return np.int64(value)
    if isinstance(value, (float, np.floating)):
        return np.float64(value)
    if isinstance(value, np.ndarray) and value.dtype != np.bool_ and np.issubdtype(value.dtype, np.number):
        return value
    return None


def _attr_read(value):
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.generic):
        return value.item()
    return value
