"""A trajectory's stored configuration and its latest checkpoint, read without the frames.

Part of drumflow.io.h5md (its docstring describes the layout; docs/formats.md, section 3)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._common import (
    fail,
)
from ._layout import CHECKPOINT, DRUM_GROUP, _attr_read
from .reader import _open_h5


@dataclass(frozen=True)
class Checkpoint:
    """Solver state stored by :meth:`TrajectoryWriter.write_checkpoint`.

    arrays   : name -> array
    attrs    : name -> value (JSON-encoded ones decoded)
    n_frames : trajectory frames in the file when the checkpoint was taken
    """

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any]
    n_frames: int


def read_run_config(path) -> tuple[str | None, str | None]:
    """(config JSON, config_hash) of a trajectory file's /parameters/drum, None where absent.

    Reads only those attributes, so it works on a file with no frame yet (a run killed
    while settling); the file must be an HDF5 file (a damaged one is refused as corrupt).
    """
    path = Path(path)
    with _open_h5(path) as f:
        grp = f.get(DRUM_GROUP)
        if not isinstance(grp, h5py.Group):
            return None, None
        config = _attr_read(grp.attrs["config"]) if "config" in grp.attrs else None
        digest = _attr_read(grp.attrs["config_hash"]) if "config_hash" in grp.attrs else None
    if config is not None:
        try:
            json.loads(str(config))
        except ValueError:  # a damaged file: every reader of the stored config is refused here, naming it
            raise fail(path, "/parameters/drum attribute config is not valid JSON") from None
    return (None if config is None else str(config)), (None if digest is None else str(digest))


def read_checkpoint(path) -> Checkpoint | None:
    """The latest complete checkpoint of a trajectory file, or None if it has none."""
    path = Path(path)
    with _open_h5(path) as f:
        root = f.get(CHECKPOINT)
        if root is None:
            return None
        cur = _attr_read(root.attrs.get("current", ""))
        if cur not in ("a", "b") or cur not in root:
            return None
        slot = root[cur]
        try:
            arrays = {name: slot[name][()] for name in slot.keys()}
            arrays = {k: (np.asarray(v) if not isinstance(v, np.ndarray) else v) for k, v in arrays.items()}
            json_keys = set(json.loads(_attr_read(slot.attrs.get("_json_keys", "[]"))))
            attrs = {}
            for key, value in slot.attrs.items():
                if key in ("_json_keys", "_n_frames"):
                    continue
                value = _attr_read(value)
                attrs[key] = json.loads(value) if key in json_keys else value
            n_frames = int(slot.attrs.get("_n_frames", -1))
        except (OSError, KeyError, ValueError) as exc:
            raise fail(path, f"unreadable checkpoint /checkpoint/{cur} ({exc})") from None
    return Checkpoint(arrays=arrays, attrs=attrs, n_frames=n_frames)
