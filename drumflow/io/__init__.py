"""drumflow.io: every file the package reads or writes (docs/formats.md).

- trajectories, H5MD 1.1: :class:`TrajectoryWriter` (with the run's :class:`RunIdentity`;
  ``drumflow.simulate_to_file`` writes a whole resumable run), :func:`read_trajectory`
  (returns an :class:`H5MDRun` that streams frames from disk),
  :func:`read_checkpoint`, :func:`copy_trajectory`
- imports from other tools: :func:`import_lammps`, :func:`import_csv`,
  :func:`import_h5md`, :func:`import_vtk` (VTK particle files; needs the vtk extra),
  :func:`import_trajectory`
- fields, NetCDF-4 with CF attributes: :func:`write_fields`, :func:`read_fields`
- ParaView: :func:`export_vtk`

All failures are one-line :class:`drumflow.types.DrumflowError` messages naming
the file (and line, column, dataset or attribute) at fault.
"""

from ..types import RunIdentity
from .fields import GRID_VARIABLES, is_fields_file, read_fields, write_fields
from .geometry_file import read_geometry_file
from .h5md import (
    Checkpoint,
    H5MDRun,
    TrajectoryWriter,
    copy_trajectory,
    is_h5md,
    read_checkpoint,
    read_run_config,
    read_trajectory,
    set_geometry,
)
from .importers import IMPORT_FORMATS, import_csv, import_h5md, import_lammps, import_trajectory
from .importers._drum import DrumGiven
from .importers.vtk_particles import import_vtk
from .vtk_export import export_vtk

__all__ = [
    "TrajectoryWriter",
    "RunIdentity",
    "H5MDRun",
    "Checkpoint",
    "read_trajectory",
    "read_checkpoint",
    "read_run_config",
    "copy_trajectory",
    "is_h5md",
    "import_lammps",
    "import_csv",
    "import_h5md",
    "import_vtk",
    "import_trajectory",
    "DrumGiven",
    "IMPORT_FORMATS",
    "write_fields",
    "read_fields",
    "is_fields_file",
    "GRID_VARIABLES",
    "export_vtk",
    "read_geometry_file",
    "set_geometry",
]
