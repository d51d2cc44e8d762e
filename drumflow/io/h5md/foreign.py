"""Other tools' H5MD files read as drumflow trajectories: the particle group, 3D data seen in a plane,
units other than SI, and a diameter the file lacks or stores per frame.

drumflow's own files need none of this (one group ``beads``, 2D, SI, a (N,) diameter): for them
:class:`Adaptation` is the identity.  Part of drumflow.io.h5md (docs/formats.md, sections 3 and 7).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._common import fail, plane_axes, unit_factor
from ._layout import PARTICLES


@dataclass(frozen=True)
class Adaptation:
    """How a file's stored frame becomes a drumflow frame (2D drum plane, SI).

    dim       : 2 or 3, the positions' and velocities' last axis
    axes      : the two columns giving the 2D x and z (3D data)
    spin_axis : the column of a (N, 3) angular velocity giving the plane's spin, with spin_sign
                (see :func:`drumflow.io._common.plane_axes`)
    av_vector : angular velocity stored as (frames, N, 3)
    f_pos, f_vel, f_av, f_time : factors to m, m/s, rad/s and s of the stored units
    """

    dim: int = 2
    axes: tuple[int, int] = (0, 1)
    spin_axis: int = 2
    spin_sign: float = 1.0
    av_vector: bool = False
    f_pos: float = 1.0
    f_vel: float = 1.0
    f_av: float = 1.0
    f_time: float = 1.0

    @property
    def columns(self) -> tuple[int, int] | None:
        """The columns of a position or velocity to read (None: all, 2D data)."""
        return self.axes if self.dim == 3 else None

    def apply(self, pos, vel, av):
        """One frame's (positions (N, 2) m, velocities (N, 2) m/s, spins (N,) rad/s or None), float64."""
        if self.dim == 3:
            pos = pos[:, self.axes]
            vel = vel[:, self.axes]
        pos = np.ascontiguousarray(pos, dtype=np.float64) * self.f_pos
        vel = np.ascontiguousarray(vel, dtype=np.float64) * self.f_vel
        if av is not None:
            if self.av_vector:
                av = self.spin_sign * av[:, self.spin_axis]
            av = np.asarray(av, dtype=np.float64) * self.f_av
        return pos, vel, av


def pick_group(f: h5py.File, path: Path, group: str | None) -> str:
    """The particle group read: ``group`` if given, else ``beads``, else the only one there is."""
    if "particles" not in f or not isinstance(f["particles"], h5py.Group):
        raise fail(path, "missing group /particles")
    if group is not None:
        g = f"/particles/{group}"
        if g not in f:
            raise fail(path, f"missing group {g}")
        return g
    if "beads" in f["particles"]:
        return PARTICLES
    names = [k for k, v in f["particles"].items() if isinstance(v, h5py.Group)]
    if len(names) == 1:
        return f"/particles/{names[0]}"
    raise fail(path, f"missing group {PARTICLES} (particle groups: {', '.join(names) or 'none'}; pass group=)")


def projection(path: Path, plane: str | None, dim: int, av_vector: bool) -> Adaptation:
    """The plane of 3D data (``plane`` needed then), in SI units until :func:`with_units`."""
    if dim == 3 or av_vector:
        if plane is None:
            raise fail(path, "3D data; pass plane='xz', 'xy' or 'yz' to select the drum plane")
        a, b, c, sign = plane_axes(plane, path)
        return Adaptation(dim=dim, axes=(a, b), spin_axis=c, spin_sign=sign, av_vector=av_vector)
    return Adaptation(dim=dim, av_vector=av_vector)


def unit_of(ds) -> Any:
    """A dataset's unit attribute (H5MD's ``unit``, or ``units``), None when it has none (SI)."""
    u = ds.attrs.get("unit")
    if u is None:
        u = ds.attrs.get("units")
    return u


def with_units(adapt: Adaptation, path: Path, g: str, position, velocity, angular_velocity, time) -> Adaptation:
    """``adapt`` with the factors to SI of the datasets' units (angular_velocity None when absent)."""
    return replace(
        adapt,
        f_pos=unit_factor(unit_of(position), "length", f"{path}: {g}/position/value"),
        f_vel=unit_factor(unit_of(velocity), "velocity", f"{path}: {g}/velocity/value"),
        f_av=(unit_factor(unit_of(angular_velocity), "rate", f"{path}: {g}/angular_velocity/value")
              if angular_velocity is not None else 1.0),
        f_time=unit_factor(unit_of(time), "time", f"{path}: {g}/position/time"),
    )


def diameters(path: Path, g: str, n_beads: int, stored, diameter=None) -> np.ndarray:
    """The (N,) bead diameters (m): ``diameter`` when given, else the dataset ``stored`` (its first frame
    when stored per frame, scaled by its unit); refused unless one finite positive value per bead."""
    if diameter is not None:
        d = np.asarray(diameter, dtype=np.float64).reshape(-1)
    else:
        d = np.asarray(stored[()], dtype=np.float64)
        if d.ndim == 2 and d.shape[0] >= 1:  # a time-dependent diameter: take the first
            d = d[0]
        d = d * unit_factor(unit_of(stored), "length", f"{path}: {g}/diameter")
    if d.shape != (n_beads,):
        raise fail(path, f"{g}/diameter has {d.size} values but position/value has N={n_beads} beads")
    if not (np.isfinite(d).all() and (d > 0).all()):
        j = int(np.flatnonzero(~(np.isfinite(d) & (d > 0)))[0])
        raise fail(path, f"{g}/diameter of bead {j} is {float(d[j])!r} m: allowed (0, inf) (finite and positive)")
    return d
