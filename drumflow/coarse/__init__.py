"""drumflow.coarse: trajectories -> coarse-grained fields on the analysis axes (SPEC section 5).

Entry point :func:`coarse_grain`.  For sweeps, the pieces: :func:`analysis_grid`
(or :func:`surface_density` per member + :func:`grid_from_density`),
:func:`accumulate_run` per member, :meth:`GridAccumulator.merge`, optionally
:func:`accumulate_local_temperature`, then :func:`fields_from_accumulators`.
"""

from .accumulators import CellAccumulator, GridAccumulator
from .axes import (AnalysisGrid, SurfaceDensity, analysis_grid, free_surface_slope,
                   grid_from_density, mean_diameter, surface_density)
from .core import (accumulate_local_temperature, accumulate_run, coarse_grain,
                   fields_from_accumulators)
from .fields import phase_map, stream_function
from .voronoi import VoronoiCells, voronoi_cells

__all__ = [
    "coarse_grain",
    "analysis_grid",
    "surface_density",
    "grid_from_density",
    "free_surface_slope",
    "mean_diameter",
    "accumulate_run",
    "accumulate_local_temperature",
    "fields_from_accumulators",
    "stream_function",
    "phase_map",
    "voronoi_cells",
    "VoronoiCells",
    "AnalysisGrid",
    "SurfaceDensity",
    "CellAccumulator",
    "GridAccumulator",
]
