"""Small frozen containers passed between the pipeline stages.

The stages (``sim``, ``coarse``, ``closure``, ``plots``) never import each
other; they exchange these plain containers, and ``io`` turns them into the
files of docs/formats.md.  Units are stated per field: SI for trajectories,
the paper's units (length ``d``, velocity ``sqrt(g d)``, temperature ``g d``,
vorticity ``sqrt(g/d)``, stream function ``d sqrt(g d)``) for fields.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

# the closure results and the error are declared in their own modules (below this one); every
# container is importable from here
from .closure_results import (
    STEP_NAMES,
    STEP_STATES as STEP_STATES,  # not in __all__, still importable from here
    STUDY_QUANTITIES,
    Check2DResult,
    ClosureResult,
    CollapseResult,
    EOSResult,
    FlowResult,
    Forms1DResult,
    FResult,
    GResult,
    RheologyResult,
    Solve2DResult,
    SpreadResult,
    SteadyResult,
    StepStatus,
)
from .errors import DrumflowError
from .geometry import Geometry

__all__ = ["Drum", "Frame", "Run", "Snapshot", "Fields", "ClosureResult", "DrumflowError", "StepStatus",
           "STUDY_QUANTITIES", "FRAME_SERIES", "STRESS_FIELDS", "TEMPERATURES",
           "EOSResult", "FResult", "GResult", "CollapseResult", "Forms1DResult", "Solve2DResult",
           "Check2DResult", "FlowResult", "SpreadResult", "SteadyResult", "RheologyResult", "STEP_NAMES",
           "rpm_to_rad_s",
           "rad_s_to_rpm", "speed_tag", "RunIdentity", "AnalysisOptions",
           "VELOCITIES"]


def rpm_to_rad_s(rpm: float) -> float:
    """Angular velocity (rad/s, + counter-clockwise) of a drum speed in rpm."""
    return float(rpm) * 2.0 * math.pi / 60.0


def rad_s_to_rpm(omega: float) -> float:
    """Drum speed (rpm) of an angular velocity (rad/s), rounded to 1e-9 rpm so that 10 rpm reads
    10, not 9.999999999999998."""
    return round(float(omega) * 60.0 / (2.0 * math.pi), 9)


def speed_tag(rpm: float) -> str:
    """The tag of a speed in file names: 6 -> "rpm6", 2.5 -> "rpm2p5", -6 -> "rpmm6"
    (a sweep's rpm6/ and fields_rpm6.nc, a report's eos_rpm6.png)."""
    return f"rpm{float(rpm):g}".replace("-", "m").replace(".", "p")


@dataclass(frozen=True)
class Drum:
    """The rigid circular drum, lab frame, SI.

    Attributes
    ----------
    radius : float
        Inner radius R (m).
    center : tuple of float
        (x, z) of the drum centre (m).
    omega : float
        Angular velocity (rad/s), positive counter-clockwise.
    gravity : tuple of float
        Gravity vector (m/s^2), normally (0, -9.81).
    """

    radius: float
    center: tuple[float, float] = (0.0, 0.0)
    omega: float = 0.0
    gravity: tuple[float, float] = (0.0, -9.81)

    @property
    def g(self) -> float:
        """Magnitude of gravity (m/s^2)."""
        return float(np.hypot(*self.gravity))

    @property
    def omega_rpm(self) -> float:
        """Rotation speed (rpm), rounded to 1e-9 rpm so that 10 rpm reads 10, not 9.999999999999998."""
        return rad_s_to_rpm(self.omega)


@dataclass(frozen=True)
class Frame:
    """One recorded instant of a trajectory, lab frame, SI.

    Attributes
    ----------
    step : int
        Time-step index.
    time : float
        Simulated time (s).
    position : ndarray, shape (N, 2)
        Bead centres (m).
    velocity : ndarray, shape (N, 2)
        Bead velocities of that step (m/s).
    angular_velocity : ndarray, shape (N,), or None
        Spins (rad/s, +CCW); None when unknown.
    step_mean_velocity : ndarray, shape (N, 2), or None
        Displacement over the frame's last time step divided by the step (m/s): the velocity
        averaged over the step, which is what the paper's code recorded; None when not recorded
        (imports).
    contact_stress : ndarray, shape (N, 2, 2), or None
        Each bead's share of sum f (x) l over its contacts (Pa m^2, 2D per unit thickness;
        [a, b] = f_a l_b, compression positive), averaged over the steps since the previous frame
        (docs/method.md, "Contact stress"); None when not recorded.
    wall_force : ndarray, shape (2,), or None
        The force the beads exert on the drum wall (N/m), averaged as ``contact_stress``.
    wall_torque : float or None
        The torque they exert on it about the drum centre (N, + counter-clockwise), averaged so.
    """

    step: int
    time: float
    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray | None = None
    step_mean_velocity: np.ndarray | None = None
    contact_stress: np.ndarray | None = None
    wall_force: np.ndarray | None = None
    wall_torque: float | None = None


@dataclass(frozen=True)
class Snapshot:
    """Per-bead values of one instantaneous frame (the paper's figure 7a, c, e).

    x, z : bead centres on the analysis axes (units of d)
    T    : per-bead granular temperature (g d)
    nu   : per-bead Voronoi volume fraction (-)
    q    : per-bead vorticity (sqrt(g/d))
    """

    x: np.ndarray
    z: np.ndarray
    T: np.ndarray
    nu: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class Fields:
    """Coarse-grained fields on square cells of side d, analysis axes, paper units.

    Arrays on the grid have shape (nz, nx); ``x`` and ``z`` are the cell centres (units of d) with
    z = 0 on the free surface and z < 0 in the pile. Cells with no sample hold NaN (``count`` 0).
    docs/formats.md (section 4) gives the fields file that holds them.

    Attributes
    ----------
    x : ndarray, shape (nx,)
        Cell centres along the free surface (units of d).
    z : ndarray, shape (nz,)
        Cell centres along its normal, z = 0 on the free surface, z < 0 in the pile (units of d).
    vx : ndarray, shape (nz, nx)
        Mean drum-frame velocity along x (sqrt(g d)).
    vz : ndarray, shape (nz, nx)
        Mean drum-frame velocity along z (sqrt(g d)).
    T : ndarray, shape (nz, nx)
        Granular temperature (g d).
    nu : ndarray, shape (nz, nx)
        Voronoi volume fraction (-).
    q : ndarray, shape (nz, nx)
        Vorticity, q = dz vx - dx vz (sqrt(g/d)).
    psi : ndarray, shape (nz, nx)
        Stream function, vx = dz psi, psi = 0 on the wall (d sqrt(g d)).
    count : ndarray, shape (nz, nx)
        Number of samples (bead-frames) per cell.
    phase : ndarray, shape (nz, nx)
        1 flowing (vx > threshold), 0 static, NaN outside.
    theta_deg : float
        Free-surface slope used for the axes (degrees).
    omega_rpm : float
        Drum speed (rpm, + counter-clockwise).
    d_mean_m : float
        Mean bead diameter d (m).
    g : float
        Gravity (m/s^2).
    n_frames : int
        Frames coarse-grained.
    n_runs : int
        Runs coarse-grained.
    threshold : float
        Flowing-phase threshold on vx (sqrt(g d)).
    origin_m : tuple of float
        Lab position (m) of the analysis origin.
    drum_radius_d : float
        Drum radius in units of d (wall at distance R from the centre).
    center_d : tuple of float
        Drum centre on the analysis axes (units of d).
    snapshot : Snapshot or None
        Per-bead values of one frame (None for none; ``snapshot_frame`` of
        :func:`drumflow.coarse_grain`).
    variances : mapping of str to ndarray
        Optional per-cell variances (name -> (nz, nx)) for error bars.
    series : mapping of str to ndarray
        Optional per-frame observables (name -> (n_frames,)): time_s (s), run (index of the run
        merged in order), kinetic_energy (g d), slope_deg (deg), layer_d (d);
        drumflow.coarse.observables, for the steady-state test.
    attrs : mapping of str to object
        Everything else worth keeping (method choices, tallies).
    stress : mapping of str to ndarray, or None
        The stress and rate fields (name -> (nz, nx), names and units in ``STRESS_FIELDS``;
        docs/method.md, "Stress fields"), None when the runs carry no contact stress (older
        trajectories, imports) or the bead density is unknown: ``attrs["stress"]`` says which.
    """

    x: np.ndarray
    z: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    T: np.ndarray
    nu: np.ndarray
    q: np.ndarray
    psi: np.ndarray
    count: np.ndarray
    phase: np.ndarray
    theta_deg: float
    omega_rpm: float
    d_mean_m: float
    g: float
    n_frames: int
    n_runs: int
    threshold: float = 0.2
    origin_m: tuple[float, float] = (0.0, 0.0)
    drum_radius_d: float = float("nan")
    center_d: tuple[float, float] = (0.0, 0.0)
    snapshot: Snapshot | None = None
    variances: Mapping[str, np.ndarray] = field(default_factory=dict)
    series: Mapping[str, np.ndarray] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)
    stress: Mapping[str, np.ndarray] | None = None


@dataclass(frozen=True)
class Provenance:
    """Where a Fields came from: kept as global attributes of the fields file (docs/formats.md,
    section 4), so that a sweep can tell whether a fields file is still the one its members give.

    velocity             : "end" or "step_mean", the bead velocity coarse-grained
    analysis_options     : the AnalysisOptions used (name -> value)
    member_config_hashes : config_hash of each trajectory, in order (None for one that has none)
    config_hash          : hash of the analysis and closure options and the members' hashes
    sim_config           : the configuration keys (flat, dotted) every member shares
    None means not recorded (a file from another tool or an older drumflow).
    """

    velocity: str | None = None
    analysis_options: Mapping[str, Any] | None = None
    member_config_hashes: tuple[str | None, ...] | None = None
    config_hash: str | None = None
    sim_config: Mapping[str, Any] | None = None

    @classmethod
    def of(cls, fields: Fields) -> Provenance:
        a = fields.attrs
        members = a.get("member_config_hashes")
        analysis, sim = a.get("analysis_options"), a.get("sim_config")
        return cls(velocity=None if a.get("velocity") is None else str(a["velocity"]),
                   analysis_options=dict(analysis) if isinstance(analysis, Mapping) else None,
                   member_config_hashes=tuple(members) if isinstance(members, (list, tuple)) else None,
                   config_hash=None if a.get("config_hash") is None else str(a["config_hash"]),
                   sim_config=dict(sim) if isinstance(sim, Mapping) else None)

    def applied_to(self, fields: Fields) -> Fields:
        """``fields`` with the attributes that differ from its own provenance set (removed where None);
        the others, including values this type does not read, are left as they are."""
        attrs, old = dict(fields.attrs), Provenance.of(fields)
        for key in _PROVENANCE_KEYS:
            value = getattr(self, key)
            if value == getattr(old, key):
                continue
            if value is None:
                attrs.pop(key, None)
            else:
                attrs[key] = list(value) if key == "member_config_hashes" else (
                    dict(value) if isinstance(value, Mapping) else value)
        return replace(fields, attrs=attrs)


_PROVENANCE_KEYS = ("velocity", "analysis_options", "member_config_hashes", "config_hash", "sim_config")


# --------------------------------------------------------------------------- names shared by the stages

# The two definitions of the granular temperature (docs/method.md, "Coarse-graining"): the cell's mean
# velocity subtracted (the paper's), or the mean velocity interpolated at the bead
TEMPERATURES = ("paper", "local")

# The per-frame observables of Fields.series (drumflow.coarse.observables): name -> (unit, meaning)
# The stress and rate fields of Fields.stress (drumflow.coarse.stress; docs/method.md, "Stress fields"):
# name -> (unit, long name); compression positive, analysis axes, rho_p the beads' material density
STRESS_FIELDS = {
    "nu_mass": ("1", "area fraction of the beads whose centre is in the cell (binned mass density / rho_p)"),
    "ux_lab": ("sqrt(g d)", "mass-weighted mean lab-frame velocity along x"),
    "uz_lab": ("sqrt(g d)", "mass-weighted mean lab-frame velocity along z"),
    "sigma_c_xx": ("rho_p g d", "contact stress xx"),
    "sigma_c_xz": ("rho_p g d", "contact stress xz (force along x, branch along z)"),
    "sigma_c_zx": ("rho_p g d", "contact stress zx (force along z, branch along x)"),
    "sigma_c_zz": ("rho_p g d", "contact stress zz"),
    "sigma_k_xx": ("rho_p g d", "kinetic stress xx, rho <u'x u'x>"),
    "sigma_k_xz": ("rho_p g d", "kinetic stress xz = zx, rho <u'x u'z>"),
    "sigma_k_zz": ("rho_p g d", "kinetic stress zz, rho <u'z u'z>"),
    "sigma_xx": ("rho_p g d", "total stress xx"),
    "sigma_xz": ("rho_p g d", "total stress xz"),
    "sigma_zx": ("rho_p g d", "total stress zx"),
    "sigma_zz": ("rho_p g d", "total stress zz"),
    "pressure": ("rho_p g d", "pressure P = (sigma_xx + sigma_zz) / 2"),
    "shear_stress": ("rho_p g d", "deviatoric shear stress tau of the symmetric part"),
    "mu": ("1", "stress ratio mu = tau / P"),
    "stress_angle_deg": ("deg", "major principal axis of the stress, from e_x towards e_z"),
    "strain_rate_xx": ("sqrt(g/d)", "strain rate e_xx = dx ux"),
    "strain_rate_xz": ("sqrt(g/d)", "strain rate e_xz = (dz ux + dx uz) / 2"),
    "strain_rate_zz": ("sqrt(g/d)", "strain rate e_zz = dz uz"),
    "shear_rate": ("sqrt(g/d)", "shear rate 2 sqrt(((e_xx - e_zz) / 2)^2 + e_xz^2)"),
    "strain_rate_angle_deg": ("deg", "axis of largest compression rate, from e_x towards e_z"),
    "misalignment_deg": ("deg", "stress angle minus strain-rate angle"),
    "inertial_number": ("1", "inertial number I = shear_rate d / sqrt(P / rho_p)"),
    "momentum_residual_x": ("rho_p g", "momentum balance residual along x, -div sigma + rho g - rho (u . grad) u"),
    "momentum_residual_z": ("rho_p g", "momentum balance residual along z"),
    "momentum_residual_rel": ("1", "momentum balance residual |r| / (rho g)"),
}

FRAME_SERIES = {
    "time_s": ("s", "time of the frame"),
    "run": ("1", "index of the run the frame belongs to (runs merged in order)"),
    "kinetic_energy": ("g d", "drum-frame kinetic energy per unit mass, 1/2 <|c - Omega x r|^2>"),
    "slope_deg": ("deg", "free-surface slope of the frame"),
    "layer_d": ("d", "flowing-layer thickness of the frame in the centre column"),
}


@dataclass(frozen=True)
class Run:
    """One trajectory held in memory: the drum, the bead diameters and its frames.

    Anything with the attributes ``drum``, ``diameter`` and a ``frames()`` method that returns a
    fresh iterator of :class:`Frame` can stand in for a Run (``drumflow.io`` returns such a reader
    for H5MD files, so frames stream from disk and can be read more than once).

    Attributes
    ----------
    drum : Drum
        The drum (lab frame, SI).
    diameter : ndarray, shape (N,)
        Bead diameters (m).
    frame_list : tuple of Frame
        The frames; ``frames()`` returns a fresh iterator over them.
    geometry : Geometry or None
        What the beads flow in (drumflow.geometry); None is the drum of ``drum``.
    """

    drum: Drum
    diameter: np.ndarray
    frame_list: tuple[Frame, ...]
    geometry: Geometry | None = None

    def frames(self):
        return iter(self.frame_list)

    @property
    def n_frames(self) -> int:
        return len(self.frame_list)


@dataclass(frozen=True)
class RunIdentity:
    """What a trajectory file records of the run that made it (docs/formats.md, section 3).

    The configuration, its hash, the steady state, and the name error messages give the file.
    :func:`drumflow.simulate_to_file` writes one; a resume, a sweep and ``--velocity step_mean``
    need the hash and the checkpoint that it writes beside it.

    Attributes
    ----------
    config_json : str or None
        The run's configuration as a JSON string (None: "{}"; appending: keep the stored one).
    config_hash : str or None
        /parameters/drum attribute ``config_hash``: the hash of the configuration that produces
        the file (None: not recorded).
    steady_state : mapping or None
        Stored as JSON in the /parameters/drum attribute ``steady_state``: when the recorded frames
        start and when the flow was measured to be steady at that speed (None: not recorded).
    label : str, Path or None
        The name error messages give the file (None: its path; a temporary file that will
        replace ``label`` names ``label``).
    """

    config_json: str | None = None
    config_hash: str | None = None
    steady_state: Mapping[str, Any] | None = None
    label: Any = None


# --------------------------------------------------------------------------- analysis options
# The bead velocity a frame gives the coarse-graining (AnalysisOptions.velocity)
VELOCITIES = ("end", "step_mean")
MAX_TIME_BLOCKS = 100


@dataclass(frozen=True)
class AnalysisOptions:
    """How trajectories are coarse-grained (every option of ``drumflow analyze``).

    :meth:`make` adds keyword overrides (``drumflow.coarse_grain(runs, options, cell=2)``).

    Attributes
    ----------
    theta_deg : float or None
        Free-surface slope (deg) to use; None measures it from the data.
    threshold : float
        Flowing phase where vx > threshold (sqrt(g d)).
    cell : float
        Cell side (units of d).
    temperature : {"paper", "local"}
        "paper" (cell mean velocity subtracted) or "local" (mean velocity interpolated at the bead).
    velocity : {"end", "step_mean"}
        Bead velocity of a frame: "end" (end of the time step) or "step_mean" (displacement over
        the step / dt, as the paper recorded; needs a trajectory written by drumflow's simulator).
    time_blocks : int
        One trajectory: the closure is also run on this many consecutive blocks of its frames,
        whose spread gives every per-speed number its error (0: not); several trajectories: each
        is a subset (docs/method.md, "Error bars").
    """

    theta_deg: float | None = None
    threshold: float = 0.2
    cell: float = 1.0
    temperature: str = "paper"
    velocity: str = "end"
    time_blocks: int = 20

    def __post_init__(self):
        if self.theta_deg is not None and not (math.isfinite(self.theta_deg) and -90 < self.theta_deg < 90):
            raise DrumflowError(f"analysis: theta = {self.theta_deg!r} is out of range: allowed (-90, 90) deg")
        if not math.isfinite(self.threshold):
            raise DrumflowError(f"analysis: threshold = {self.threshold!r} must be a finite number (sqrt(g d))")
        if not (math.isfinite(self.cell) and 0.1 <= self.cell <= 20):
            raise DrumflowError(f"analysis: cell = {self.cell!r} is out of range: allowed [0.1, 20] d")
        if self.temperature not in TEMPERATURES:
            raise DrumflowError(f"analysis: temperature = {self.temperature!r} is not one of "
                                f"{', '.join(TEMPERATURES)}")
        if self.velocity not in VELOCITIES:
            raise DrumflowError(f"analysis: velocity = {self.velocity!r} is not one of {', '.join(VELOCITIES)}")
        if isinstance(self.time_blocks, bool) or not isinstance(self.time_blocks, numbers.Integral) or not (
                self.time_blocks == 0 or 2 <= self.time_blocks <= MAX_TIME_BLOCKS):
            raise DrumflowError(f"analysis: time_blocks = {self.time_blocks!r} is out of range: allowed 0 (none) "
                                f"or an integer in [2, {MAX_TIME_BLOCKS}]")

    @classmethod
    def make(cls, options: AnalysisOptions | Mapping | None = None, **overrides) -> AnalysisOptions:
        """Options from an instance or mapping, with keyword overrides.

        Parameters
        ----------
        options : AnalysisOptions, mapping or None
            The base: an instance, a mapping of its fields, or None for the defaults.
        **overrides
            Fields to set on top of ``options``.

        Returns
        -------
        AnalysisOptions
            The options, validated.

        Raises
        ------
        DrumflowError
            For an unknown option, or a value out of its range.
        """
        base = options.to_dict() if isinstance(options, AnalysisOptions) else dict(options or {})
        kw = {**base, **overrides}
        unknown = sorted(set(kw) - {f.name for f in fields(cls)})
        if unknown:
            raise DrumflowError(f"analysis: unknown option {unknown[0]!r}; known: "
                                f"{', '.join(f.name for f in fields(cls))}")
        return cls(**kw)

    def to_dict(self) -> dict:
        """The options as a plain mapping (name -> value), as fields files record them.

        Returns
        -------
        dict
            Field name -> value.
        """
        return asdict(self)
