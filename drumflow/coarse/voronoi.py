"""Per-bead Voronoi volume fraction and vorticity (docs/method.md, "Coarse-graining").

Cells: the Voronoi cell of each bead, intersected with the drum (the wall
approximated by tangent lines, outward error below ``wall_tolerance``) and with
a disk of radius ``cap`` about the bead.  The disk is the free-surface cap: an
interior cell of a dense packing lies well within one diameter of its bead, so
only cells that open onto the free surface (or onto empty space) are cut, and
none is unbounded or huge.

Vorticity: the cell is dilated by 2 about the bead, so that the edge shared
with neighbour j passes through j's centre; ``q_i = Gamma_i / (4 A_i)`` with
``Gamma_i = sum_j c_j . s_j`` taken clockwise, which is the sign of
``q = dz vx - dx vz`` (simple shear ``v = (s z, 0)`` gives ``+s``, a
counter-clockwise rotation ``w (-z, x)`` gives ``-2 w``).  Boundary beads --
those whose cell has a wall edge or a cap edge, or reaches farther than
``cap`` -- have no neighbour on some edge; their q is NaN and they are left
out of the q averages (their nu is kept).

Other geometries (a silo, an incline: :func:`geometry_walls`) replace the drum by their walls: a
segment clips, by its line, the cells of the beads that project into its span (so the silo's
floor does not close its outlet); a periodic x adds the images of the seeds near either end; the
glued beads of a rough base are seeds at rest whose own cells are dropped.  The cap stays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from drumflow.types import DrumflowError

from ._voronoi_kernels import voronoi_kernel, walls_voronoi_kernel

__all__ = ["VoronoiCells", "voronoi_cells", "geometry_walls"]

IMAGE_CAPS = 2.5  # periodic images of the seeds within this many caps of either end (2 caps suffice)


class VoronoiCells(NamedTuple):
    """Per-bead results; lengths in the caller's unit.

    area      : (N,) bounded Voronoi area (length^2), NaN outside the drum
    nu        : (N,) volume fraction pi d_i^2 / (4 A_i)
    vorticity : (N,) q_i = dz vx - dx vz (velocity / length), NaN at boundary beads
    interior  : (N,) bool, cell bounded by real neighbours only
    """

    area: np.ndarray
    nu: np.ndarray
    vorticity: np.ndarray
    interior: np.ndarray


def voronoi_cells(x, z, vx, vz, diameter, *, drum_center=None, drum_radius=None, cap=None,
                  wall_tolerance=None, bin_size=None, segments=None, period=None, fixed=None) -> VoronoiCells:
    """Bounded Voronoi cells of one frame, with nu and q per bead.

    x, z         : (N,) bead centres (any length unit, e.g. d)
    vx, vz       : (N,) bead velocities (velocity unit)
    diameter     : (N,) bead diameters (length unit)
    drum_center  : (2,) drum centre; drum_radius : drum radius (length unit)
    cap          : cap radius about each bead; default one mean diameter
    wall_tolerance : largest outward offset of the polygonal wall; default 1e-4 d
    bin_size     : cell-list bin; default 0.7 mean diameter
    Instead of a drum (the walls of a silo or an incline, :func:`geometry_walls` gives them):
    segments     : (S, 4) p0x, p0z, p1x, p1z, beads on the left of p0 -> p1; each clips, by its
                   line, the beads that project into its span (a gap between segments stays open)
    period       : (x0, length): x periodic, cells built with the images of the seeds within
                   2.5 caps of either end (length at least 2.5 caps)
    fixed        : (K, 2) glued beads, at rest: seeds that cut the cells and get none
    """
    if drum_radius is None:
        return _walls_cells(x, z, vx, vz, diameter, cap, bin_size, segments, period, fixed)
    if segments is not None or period is not None or fixed is not None:
        raise DrumflowError("voronoi_cells: give either the drum (drum_center, drum_radius) or segments, "
                            "period and fixed seeds, not both")
    x, z, vx, vz, diameter, cap, h, out = _prepare(x, z, vx, vz, diameter, cap, bin_size)
    if x.shape[0] == 0:
        return _cells(diameter, *out)
    d_mean = float(diameter.mean())
    tol = 1e-4 * d_mean if wall_tolerance is None else float(wall_tolerance)
    radius = float(drum_radius)
    # tangent lines at angular step dphi leave an outward sagitta radius*dphi^2/8
    dphi = float(np.sqrt(8.0 * tol / radius))
    voronoi_kernel(x, z, vx, vz, float(drum_center[0]), float(drum_center[1]), radius, cap, h, dphi, *out)
    return _cells(diameter, *out)


def _prepare(x, z, vx, vz, diameter, cap, bin_size):
    """The beads as the kernels take them (contiguous float64), the cap and bin size (defaults one and
    0.7 mean diameters), and the kernels' outputs (area, circulation, interior) to fill."""
    x, z, vx, vz, diameter = (np.ascontiguousarray(a, dtype=np.float64) for a in (x, z, vx, vz, diameter))
    n = x.shape[0]
    d_mean = float(diameter.mean()) if n else 1.0
    cap = d_mean if cap is None else float(cap)
    h = 0.7 * d_mean if bin_size is None else float(bin_size)
    return x, z, vx, vz, diameter, cap, h, (np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_))


def _cells(diameter, area, circ, interior) -> VoronoiCells:
    """nu = bead area / cell area and q = circulation / (4 cell area), per bead."""
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = np.pi * diameter**2 / (4.0 * area)
        q = circ / (4.0 * area)
    return VoronoiCells(area, nu, q, interior)


def _walls_cells(x, z, vx, vz, diameter, cap, bin_size, segments, period, fixed) -> VoronoiCells:
    """voronoi_cells without a drum: segment walls, periodic x and glued beads (see there)."""
    if segments is None and period is None and fixed is None:
        raise DrumflowError("voronoi_cells: no wall: give drum_center and drum_radius, or segments, period "
                            "or fixed seeds")
    x, z, vx, vz, diameter, cap, h, out = _prepare(x, z, vx, vz, diameter, cap, bin_size)
    n = x.shape[0]
    if n == 0:
        return _cells(diameter, *out)
    seg = np.zeros((0, 4)) if segments is None else np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
    fx = np.zeros((0, 2)) if fixed is None else np.asarray(fixed, dtype=np.float64).reshape(-1, 2)
    sx = np.concatenate((x, fx[:, 0]))
    sz = np.concatenate((z, fx[:, 1]))
    svx = np.concatenate((vx, np.zeros(fx.shape[0])))
    svz = np.concatenate((vz, np.zeros(fx.shape[0])))
    if period is not None:
        x0, length = float(period[0]), float(period[1])
        margin = IMAGE_CAPS * cap
        if not (np.isfinite(x0) and np.isfinite(length) and length >= margin):
            raise DrumflowError(f"voronoi_cells: period length = {length!r} is out of range: allowed at "
                                f"least {IMAGE_CAPS:g} caps ({margin!r})")
        sx = x0 + np.mod(sx - x0, length)
        lo = np.flatnonzero(sx < x0 + margin)          # images one period to the right
        hi = np.flatnonzero(sx >= x0 + length - margin)  # and to the left
        src = np.concatenate((np.arange(sx.size), lo, hi))
        sx = np.concatenate((sx, sx[lo] + length, sx[hi] - length))
        sz, svx, svz = sz[src], svx[src], svz[src]
    walls_voronoi_kernel(np.ascontiguousarray(sx), np.ascontiguousarray(sz), np.ascontiguousarray(svx),
                         np.ascontiguousarray(svz), n, seg, cap, h, *out)
    return _cells(diameter, *out)


def geometry_walls(geometry, length_m: float) -> dict:
    """The walls of a silo or an incline as :func:`voronoi_cells` keywords (segments, period, fixed),
    in units of ``length_m`` (m) on the geometry's analysis axes (its lab frame, origin (0, 0)).

    Arcs are refused: a drum goes through drum_center and drum_radius."""
    if geometry.arcs:
        raise DrumflowError(f"geometry kind = {geometry.kind!r} has an arc wall: allowed only segments, "
                            "periodic x and glued beads here (a drum takes drum_center and drum_radius)")
    inv = 1.0 / float(length_m)
    out = {}
    if geometry.segments:
        out["segments"] = np.array([(*s.p0, *s.p1) for s in geometry.segments], dtype=float) * inv
    if geometry.periodic is not None:
        out["period"] = (geometry.periodic.x0 * inv, geometry.periodic.length * inv)
    if geometry.fixed is not None:
        out["fixed"] = geometry.fixed.position * inv
    return out
