"""Trajectories as H5MD 1.1 files (docs/formats.md, section 3), written frame by frame.

Layout written by :class:`TrajectoryWriter` (SI units, lab frame)::

    /h5md                     attrs version=[1,1]
    /h5md/author              attrs name
    /h5md/creator             attrs name="drumflow", version
    /h5md/modules/units       attrs version=[1,0], system="SI"    (H5MD units module)
    /particles/beads/box      attrs dimension=2, boundary=["none","none"]
    /particles/beads/position/{value,step,time}          value (frames, N, 2), unit "m"
    /particles/beads/velocity/{value,step,time}          value (frames, N, 2), unit "m/s"
    /particles/beads/angular_velocity/{value,step,time}  value (frames, N), unit "rad/s" (+CCW)
    /particles/beads/diameter                            (N,), unit "m"
    /particles/beads/id                                  (N,) int, optional (source ids on import)
    /parameters/drum          attrs radius (m), center (2,) (m), omega (rad/s, +CCW),
                              gravity (2,) (m/s^2), config (JSON string)
    /checkpoint               optional, see :meth:`TrajectoryWriter.write_checkpoint`

``step`` (int64) and ``time`` (float64, unit "s") are explicit per-frame datasets;
those of velocity and angular_velocity are HDF5 hard links to the position ones
(H5MD allows this for elements sampled together).  The file is flushed after
every frame, so a writer killed half-way leaves a valid file with the frames
written so far; :func:`read_trajectory` drops a trailing, partially written
frame (lengths are taken as the minimum over value/step/time, and a trailing
frame still holding the fill values, step -1 or time NaN, is ignored).
"""

from __future__ import annotations

from ._layout import _DRUM_KEYS, CHECKPOINT, DRUM_GROUP, H5MD_VERSION, PARTICLES, STEP_MEAN_VELOCITY, VELOCITIES  # noqa: F401
from .checkpoint import Checkpoint, read_checkpoint, read_run_config  # noqa: F401
from .reader import H5MDRun, is_h5md, read_trajectory  # noqa: F401
from .writer import TrajectoryWriter, copy_trajectory, set_geometry  # noqa: F401

__all__ = [
    "TrajectoryWriter",
    "H5MDRun",
    "Checkpoint",
    "read_trajectory",
    "read_checkpoint",
    "read_run_config",
    "is_h5md",
]
