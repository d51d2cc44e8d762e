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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._voronoi_kernels import voronoi_kernel

__all__ = ["VoronoiCells", "voronoi_cells"]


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


def voronoi_cells(x, z, vx, vz, diameter, *, drum_center, drum_radius, cap=None,
                  wall_tolerance=None, bin_size=None) -> VoronoiCells:
    """Bounded Voronoi cells of one frame, with nu and q per bead.

    x, z         : (N,) bead centres (any length unit, e.g. d)
    vx, vz       : (N,) bead velocities (velocity unit)
    diameter     : (N,) bead diameters (length unit)
    drum_center  : (2,) drum centre; drum_radius : drum radius (length unit)
    cap          : cap radius about each bead; default one mean diameter
    wall_tolerance : largest outward offset of the polygonal wall; default 1e-4 d
    bin_size     : cell-list bin; default 0.7 mean diameter
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    z = np.ascontiguousarray(z, dtype=np.float64)
    vx = np.ascontiguousarray(vx, dtype=np.float64)
    vz = np.ascontiguousarray(vz, dtype=np.float64)
    diameter = np.ascontiguousarray(diameter, dtype=np.float64)
    n = x.shape[0]
    area = np.empty(n)
    circ = np.empty(n)
    interior = np.empty(n, dtype=np.bool_)
    if n == 0:
        return VoronoiCells(area, area.copy(), circ, interior)
    d_mean = float(diameter.mean())
    cap = d_mean if cap is None else float(cap)
    tol = 1e-4 * d_mean if wall_tolerance is None else float(wall_tolerance)
    h = 0.7 * d_mean if bin_size is None else float(bin_size)
    radius = float(drum_radius)
    # tangent lines at angular step dphi leave an outward sagitta radius*dphi^2/8
    dphi = float(np.sqrt(8.0 * tol / radius))
    voronoi_kernel(x, z, vx, vz, float(drum_center[0]), float(drum_center[1]), radius,
                   cap, h, dphi, area, circ, interior)
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = np.pi * diameter**2 / (4.0 * area)
        q = circ / (4.0 * area)
    return VoronoiCells(area, nu, q, interior)
