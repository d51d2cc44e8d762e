"""drumflow.coarse: trajectories -> coarse-grained fields on the analysis axes (docs/method.md, "Coarse-graining").

Entry point :func:`coarse_grain`.  For sweeps, the pieces: :func:`analysis_grid`
(or :func:`surface_density` per member, merged, then :func:`grid_from_density`),
:func:`accumulate_run` per member, :meth:`GridAccumulator.merge` (Chan et al.,
exact), optionally :func:`accumulate_local_temperature` per member, then
:func:`fields_from_accumulators`.

Methods, in short (details in each module):

- axes (:mod:`.axes`): free surface = half-bulk iso-line of a bead-area density
  on a gravity-aligned lab grid, line fit over the central half of the drum;
  e_x downhill (lab -x for Omega > 0: the frame is then mirrored), e_z the
  outward normal, origin = surface point closest to the drum centre.
- nu and q (:mod:`.voronoi`): own half-plane-clipping Voronoi (no Qhull),
  cells clipped by the drum wall and by a disk of 1 d about each bead (the
  free-surface cap); q from the circulation around the cell dilated by 2,
  over the dilated area; beads on the wall or the cap get no q.
- psi (:mod:`.stream`): exact integral of the piecewise-linear vx profile of
  each column from the exact wall height.

A run with a ``geometry`` (drumflow.geometry) that is a silo or an incline takes the same entry
points: the axes come from the geometry (:func:`geometry_grid`, no surface fit), the cells are
clipped by its walls (:func:`geometry_walls`), psi is integrated from its walls
(:func:`silo_stream_function`, :func:`incline_stream_function`); docs/method.md, "Geometries
beyond the drum".
"""

from .accumulators import CellAccumulator, GridAccumulator
from .axes import (
    AnalysisGrid,
    SurfaceDensity,
    analysis_grid,
    free_surface_slope,
    geometry_grid,
    grid_from_density,
    mean_diameter,
    surface_density,
    time_blocks,
)
from .field_pass import (
    accumulate_local_temperature,
    accumulate_run,
    fields_from_accumulators,
    subset_fields,
)
from .passes import CoarseGrained, coarse_grain, coarse_grain_runs
from .stream import incline_stream_function, phase_map, silo_stream_function, stream_function
from .voronoi import VoronoiCells, geometry_walls, voronoi_cells

__all__ = [
    "coarse_grain",
    "coarse_grain_runs",
    "CoarseGrained",
    "analysis_grid",
    "surface_density",
    "grid_from_density",
    "geometry_grid",
    "free_surface_slope",
    "mean_diameter",
    "accumulate_run",
    "accumulate_local_temperature",
    "fields_from_accumulators",
    "subset_fields",
    "time_blocks",
    "stream_function",
    "silo_stream_function",
    "incline_stream_function",
    "phase_map",
    "voronoi_cells",
    "geometry_walls",
    "VoronoiCells",
    "AnalysisGrid",
    "SurfaceDensity",
    "CellAccumulator",
    "GridAccumulator",
]
