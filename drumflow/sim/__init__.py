"""Stage 1: Non-Smooth Contact Dynamics simulation of disks in a rotating drum.

Entry points: :func:`simulate` (a run of the protocol, iterated for frames),
:func:`load_config` / :func:`preset` (typed configuration), and the lower-level
:class:`Solver` for validation cases.
"""

from .config import (
    BeadConfig,
    DrumConfig,
    MaterialConfig,
    ProtocolConfig,
    SimConfig,
    SolverConfig,
    load_config,
    preset,
    with_overrides,
)
from .run import RunCheckpoint, Simulation, simulate
from .solver import BeadState, SimulationDiverged, Solver

__all__ = [
    "simulate",
    "Simulation",
    "RunCheckpoint",
    "SimConfig",
    "DrumConfig",
    "BeadConfig",
    "MaterialConfig",
    "SolverConfig",
    "ProtocolConfig",
    "load_config",
    "preset",
    "with_overrides",
    "Solver",
    "SimulationDiverged",
    "BeadState",
]
