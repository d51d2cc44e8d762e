"""Filling the drum: polydisperse beads on a loose lattice in the lower part.

The beads start on a square lattice slightly wider than the largest bead,
with a seeded jitter and small random velocities, and are then settled at
rest by the solver itself (see :mod:`drumflow.sim.run`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import DrumflowError
from .config import SimConfig
from .solver import BeadState

__all__ = ["initial_packing", "FillReport", "fill_report", "box_fill_report"]


def initial_packing(config: SimConfig, rng: np.random.Generator) -> BeadState:
    """Beads of diameters uniform in [d_min, d_max] on a loose lattice at the bottom of the drum
    (of the silo, above the incline's base)."""
    if config.kind != "drum":
        return _box_packing(config, rng)
    b = config.beads
    R = config.drum.radius
    d = rng.uniform(b.d_min, b.d_max, size=b.count)
    spacing = 1.05 * b.d_max
    half = spacing / 2.0
    k = int(np.ceil(R / spacing)) + 1
    ix, iz = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    px = ix.ravel() * spacing
    pz = iz.ravel() * spacing
    inside = np.hypot(px, pz) <= R - half - 0.02 * spacing
    px, pz = px[inside], pz[inside]
    if px.size < b.count:
        raise DrumflowError(
            f"config: beads.count = {b.count} cannot fit: allowed [1, {px.size}] for the initial "
            f"lattice in a drum of diameter {config.drum.diameter} m"
        )
    # lowest sites first; ties broken at random so the fill is not biased sideways
    order = np.lexsort((rng.random(px.size), pz))[: b.count]
    pos = np.column_stack([px[order], pz[order]])
    jitter = 0.5 * (spacing - d[:, None])
    pos += rng.uniform(-1.0, 1.0, size=pos.shape) * 0.9 * jitter
    vel = rng.normal(0.0, 0.02, size=pos.shape)
    return BeadState(position=pos, velocity=vel, spin=np.zeros(b.count), radius=0.5 * d, density=b.density)


def _box_packing(config: SimConfig, rng: np.random.Generator) -> BeadState:
    """The lattice of :func:`initial_packing` in the geometry's box: from the silo's floor, or from
    one bead above the incline's base, lowest rows first."""
    b = config.beads
    geo = config.make_geometry()
    x_lo, _, x_hi, z_hi = geo.box
    floor = 0.0 if geo.kind == "silo" else float(geo.fixed.radius.max()) + 0.1 * b.d_max
    d = rng.uniform(b.d_min, b.d_max, size=b.count)
    spacing = 1.05 * b.d_max
    nx = int(np.floor((x_hi - x_lo) / spacing))
    if geo.kind == "silo":  # clear of both walls
        nx = int(np.floor((x_hi - x_lo - 0.1 * spacing) / spacing))
    rows = int(np.ceil(b.count / nx))
    top = floor + rows * spacing
    limit = z_hi - 2.0 * spacing if geo.inflow is not None else z_hi
    if top > limit:
        most = nx * int((limit - floor) / spacing)
        raise DrumflowError(f"config: beads.count = {b.count} cannot fit: allowed [1, {most}] "
                            f"below geometry.height = {config.geometry.height!r} m")
    x0 = x_lo + 0.5 * ((x_hi - x_lo) - nx * spacing) + 0.5 * spacing
    ix, iz = np.meshgrid(np.arange(nx), np.arange(rows))
    px = x0 + ix.ravel() * spacing
    pz = floor + (iz.ravel() + 0.5) * spacing
    order = np.lexsort((rng.random(px.size), pz))[: b.count]
    pos = np.column_stack([px[order], pz[order]])
    jitter = 0.5 * (spacing - d[:, None])
    pos += rng.uniform(-1.0, 1.0, size=pos.shape) * 0.9 * jitter
    vel = rng.normal(0.0, 0.02, size=pos.shape)
    return BeadState(position=pos, velocity=vel, spin=np.zeros(b.count), radius=0.5 * d, density=b.density)


@dataclass(frozen=True)
class FillReport:
    """Outcome of the filling: bead count, free-surface height and packing fraction.

    fill_level      : height of the free surface above the drum bottom, over the drum diameter
    surface_z       : free-surface height relative to the drum centre (m)
    packing_fraction: bead area over the drum area below the free surface
    """

    count: int
    fill_level: float
    surface_z: float
    packing_fraction: float


def box_fill_report(state: BeadState, x_lo: float, x_hi: float, floor: float, height: float) -> FillReport:
    """:func:`fill_report` of a pile in a box (the silo from its floor, the incline's layer from
    its base): the surface from the top beads of 4 d columns across the whole width; fill_level
    is the surface's height over ``height`` (m)."""
    x, z = state.position[:, 0], state.position[:, 1]
    r = state.radius
    width = 4.0 * r.mean()
    col = np.floor((x - x_lo) / width).astype(np.int64)
    tops = [float(np.max(z[col == c] + r[col == c])) for c in np.unique(col)]
    surface = float(np.median(tops)) if tops else float(z.max())
    area = (x_hi - x_lo) * (surface - floor)
    phi = float(np.sum(np.pi * r**2) / area) if area > 0 else float("nan")
    return FillReport(count=int(r.size), fill_level=float((surface - floor) / height), surface_z=surface,
                      packing_fraction=phi)


def fill_report(state: BeadState, radius: float) -> FillReport:
    """Measure the fill of a settled pile (surface from the top beads of central columns)."""
    x, z = state.position[:, 0], state.position[:, 1]
    r = state.radius
    width = 4.0 * r.mean()
    edges = np.arange(-0.5 * radius, 0.5 * radius + width, width)
    col = np.digitize(x, edges)
    tops = []
    for c in np.unique(col):
        if c == 0 or c == len(edges):
            continue
        sel = col == c
        top = np.argmax(z[sel])
        tops.append(z[sel][top] + r[sel][top])
    surface = float(np.median(tops)) if tops else float(z.max())
    surface = min(surface, radius)
    # circular segment below the level z = surface
    h = surface + radius
    seg = radius**2 * np.arccos((radius - h) / radius) - (radius - h) * np.sqrt(max(2 * radius * h - h * h, 0.0))
    phi = float(np.sum(np.pi * r**2) / seg) if seg > 0 else float("nan")
    return FillReport(count=int(r.size), fill_level=float(h / (2 * radius)), surface_z=surface, packing_fraction=phi)
