"""A geometry file: the walls of a flow that drumflow did not simulate, for ``drumflow import
--geometry FILE`` (docs/formats.md, section 7).

TOML (or JSON) with the keys of :meth:`drumflow.geometry.Geometry.to_dict`: ``kind`` ("silo",
"incline" or "custom"), ``gravity`` [g_x, g_z] (m/s^2), ``box`` [x_min, z_min, x_max, z_max] (m,
where the beads can be), and the walls: ``segments`` [[p0, p1], ...] (m, the beads on the left
going p0 -> p1), ``arcs`` (tables of center, radius, omega), ``fixed`` (position, radius of glued
beads), ``periodic`` (x0, length); ``params`` holds the sizes reports quote (a silo's width,
height, outlet).  All in the drum plane of the import (x right, z up), SI.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from ..geometry import Geometry
from ..types import DrumflowError

__all__ = ["read_geometry_file"]


def read_geometry_file(path) -> Geometry:
    """The :class:`~drumflow.geometry.Geometry` of a TOML or JSON file; a file that cannot be read, or
    a geometry that is not valid, is refused in one line naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DrumflowError(f"{path}: cannot read the geometry file: {exc.strerror}") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise DrumflowError(f"{path}: not a valid geometry file: {exc}") from None
    try:
        return Geometry.from_dict(data)
    except DrumflowError as exc:
        raise DrumflowError(f"{path}: {exc}") from None
