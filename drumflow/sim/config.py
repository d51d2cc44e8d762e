"""Simulation configuration: typed, frozen, validated, loadable from TOML.

Presets: ``paper`` (the drum of Bonamy et al.; every value in drumflow/presets/paper.toml),
``quick`` (same beads and materials in a smaller drum, for demos and tests), and ``silo`` and
``incline`` (the same beads in the other two flows, docs/method.md "Geometries").
All values are SI.  Every value is checked on construction against the table of the keys
(:mod:`drumflow.sim._config_table`: type, range, unit, meaning of each) and a bad one is
refused with a :class:`~drumflow.types.DrumflowError` that names the key, the
value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from ..types import DrumflowError, rpm_to_rad_s
from ._config_table import FILL_MAX, check

__all__ = [
    "DrumConfig",
    "GeometryConfig",
    "BeadConfig",
    "MaterialConfig",
    "SolverConfig",
    "ProtocolConfig",
    "SimConfig",
    "PRESETS",
    "preset",
    "load_config",
    "config_from_dict",
    "with_overrides",
    "count_for_fill",
    "read_toml",
    "FILL_MAX",
]


def _check_fields(part, section: str | None = None) -> None:
    """Check every plain field of the dataclass ``part`` against the table (``section.name`` keys);
    the sections of a :class:`SimConfig` are checked on their own construction."""
    for f in fields(part):
        value = getattr(part, f.name)
        if not dataclasses.is_dataclass(value):
            check(f"{section}.{f.name}" if section else f.name, value)


@dataclass(frozen=True)
class DrumConfig:
    """The drum: inner diameter (m) and rotation speed (rpm, + counter-clockwise)."""

    diameter: float = 0.45
    rpm: float = 6.0

    def __post_init__(self):
        _check_fields(self, "drum")

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def omega(self) -> float:
        """Angular velocity (rad/s)."""
        return rpm_to_rad_s(self.rpm)


@dataclass(frozen=True)
class BeadConfig:
    """Disks: count, diameters uniform in [d_min, d_max] (m), density (kg/m^3)."""

    count: int = 7183
    d_min: float = 3.0e-3
    d_max: float = 3.6e-3
    density: float = 2700.0

    def __post_init__(self):
        _check_fields(self, "beads")
        if self.d_max < self.d_min:
            raise DrumflowError(
                f"config: beads.d_max = {self.d_max!r} is out of range: allowed [beads.d_min = {self.d_min!r}, inf)"
            )

    @property
    def d_mean(self) -> float:
        return 0.5 * (self.d_min + self.d_max)

    @property
    def mean_area(self) -> float:
        """Mean disk area (m^2): pi E[d^2] / 4, with E[d^2] = (a^2 + ab + b^2) / 3 for d uniform in [a, b]."""
        return math.pi / 12.0 * (self.d_min**2 + self.d_min * self.d_max + self.d_max**2)


def count_for_fill(fill: float, drum_diameter: float, beads: BeadConfig) -> int:
    """Bead count whose disks cover ``fill`` of the drum's area (``beads.fill``, docs/formats.md).

    fill: solid area fraction of the drum (total disk area / drum area); the paper's drum,
    7183 disks of 3.0-3.6 mm in 45 cm, has 0.3873.  Keeping it while the diameters change
    keeps the drum equally full.
    """
    check("beads.fill", fill)
    drum_area = math.pi * (0.5 * drum_diameter) ** 2
    return max(1, round(fill * drum_area / beads.mean_area))


@dataclass(frozen=True)
class MaterialConfig:
    """Contact laws: Newton restitution and Coulomb friction, bead-bead and bead-wall."""

    restitution_bead: float = 0.46
    restitution_wall: float = 0.46
    friction_bead: float = 0.4
    friction_wall: float = 0.95

    def __post_init__(self):
        _check_fields(self, "materials")


@dataclass(frozen=True)
class SolverConfig:
    """Moreau-Jean time stepping and the nonlinear Gauss-Seidel contact solver.

    What each key does, its unit and range: :data:`~drumflow.sim._config_table.CONFIG_KEYS`
    (``drumflow config`` prints them); why the defaults are what they are: docs/results.md,
    "Why the solver defaults".

    domains     : results depend on this number, never on the number of threads
    interleave  : each domain's sweep takes its contacts from this many stretches of the order in
                  turn (1: straight through; 4, the default since issue 30, passed the paired-packing
                  test with the extrapolation); stretches keep at least Solver.MIN_STRETCH contacts,
                  so small drums are swept straight through whatever the setting; a stored
                  configuration without the key (written before it existed) reads as 1
    guard_overlap : the run stops (frames so far kept) when a contact overlaps by more than this
                  fraction of d_min at the end of a step, or a bead leaves the drum by more; NaN
                  velocities or positions always stop it
    guard_capped_share : counted after the first 200 steps of a phase
    acceleration : "anderson" (the default) takes a step between sweeps along the last change of the
                  impulses (drumflow/sim/_accelerate.py), "none" the plain sweeps; stored only when
                  not "none" (the value of every file written before it existed), so that their
                  config_hash is unchanged and a stored configuration without it reads as "none"
    lanes       : 4 (the default since issue 30's replication on 60 paired packings) solves four
                  consecutive contacts of the sweep at once with vector arithmetic where they share
                  no bead (drumflow/sim/_packets.py: those of an order interleaved from 4 or more
                  stretches), 1 one at a time; the same sweep order, the same results but for
                  rounding; drums with fewer than 4 stretches per domain run the scalar sweep
                  either way; stored only when not 1, so that files written before the key keep
                  their config_hash and a stored configuration without it reads as 1
    interfaces  : "one" sweeps the contacts between two domains' beads as one group after the
                  domains, on one thread; "coloured" cuts them by boundary, and sweeps the boundaries
                  between domains k and k+1 for even k in parallel, then those for odd k; on 2
                  threads a phase of more than 2 groups is shared out from both ends, so that the
                  faster thread sweeps more of them (drumflow/sim/_nlgs.py, group_phases); with 3
                  domains or more another sweep order, so other results (with 2, the order of
                  "one": a single boundary); stored only when not "one"
    """

    dt: float = 1.0e-3
    theta: float = 0.5
    tolerance: float = 1.0e-3
    criterion: str = "impulse"
    velocity_tolerance: float = 6.0e-3
    max_iterations: int = 1000
    alert: float = 0.2
    relaxation: float = 1.0
    domains: int = 2
    threads: int = 0
    order: str = "list"
    symmetric: bool = False
    interleave: int = 4
    acceleration: str = "anderson"
    lanes: int = 4
    interfaces: str = "one"
    guard_overlap: float = 0.5
    guard_capped_share: float = 0.9

    def __post_init__(self):
        _check_fields(self, "solver")
        if self.lanes not in (1, 4):
            raise DrumflowError(f"config: solver.lanes = {self.lanes!r} is not allowed: allowed 1, 4")


@dataclass(frozen=True)
class ProtocolConfig:
    """Fill, settle at rest, rotate the transient, then record frames evenly (each key:
    :data:`~drumflow.sim._config_table.CONFIG_KEYS`)."""

    settle_time: float = 3.0
    settle_speed: float = 2.0e-3
    transient_turns: float = 1.0
    record_turns: float = 1.0
    frames: int = 400

    def __post_init__(self):
        _check_fields(self, "protocol")


@dataclass(frozen=True)
class GeometryConfig:
    """What the beads flow in (each key: :data:`~drumflow.sim._config_table.CONFIG_KEYS`): the drum
    of the [drum] section, a silo or an inclined plane; :meth:`SimConfig.make_geometry` builds the
    :class:`~drumflow.geometry.Geometry`.  Stored only when not a drum (files without it are drums)."""

    kind: str = "drum"
    width: float = 0.10
    height: float = 0.20
    outlet: float = 0.02
    length: float = 0.132
    angle_deg: float = 24.0
    transient_time: float = 3.0
    record_time: float = 3.0

    def __post_init__(self):
        _check_fields(self, "geometry")
        need = {"silo": ("width", "height", "outlet", "record_time"),
                "incline": ("length", "height", "record_time")}.get(self.kind, ())
        for name in need:
            if not getattr(self, name) > 0:
                raise DrumflowError(f"config: geometry.{name} = {getattr(self, name)!r} is out of range: "
                                    f"allowed (0, inf) for a {self.kind}")


@dataclass(frozen=True)
class SimConfig:
    """A whole run: drum, beads, materials, solver, protocol, gravity (m/s^2), seed, and the
    geometry (the drum unless geometry.kind says otherwise)."""

    drum: DrumConfig = field(default_factory=DrumConfig)
    beads: BeadConfig = field(default_factory=BeadConfig)
    materials: MaterialConfig = field(default_factory=MaterialConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    gravity: float = 9.81
    seed: int = 0
    geometry: GeometryConfig = field(default_factory=GeometryConfig)

    def __post_init__(self):
        _check_fields(self)  # gravity, seed
        if self.geometry.kind != "drum":
            self.make_geometry()  # refuses a silo or incline that cannot be built, naming the key
            return
        if self.beads.d_max >= self.drum.radius:
            raise DrumflowError(
                f"config: beads.d_max = {self.beads.d_max!r} is out of range: "
                f"allowed (0, drum radius = {self.drum.radius!r})"
            )
        # A fill that cannot fit: the beads at a loose packing fraction of 0.80
        # must fit in the drum (the paper's drum is half full at about 0.82).
        needed = self.beads.count * self.beads.mean_area / 0.80
        available = math.pi * self.drum.radius**2 * 0.95
        if needed > available:
            max_count = int(self.beads.count * available / needed)
            raise DrumflowError(
                f"config: beads.count = {self.beads.count} cannot fit: allowed [1, {max_count}] "
                f"in a drum of diameter {self.drum.diameter} m"
            )

    @property
    def kind(self) -> str:
        """The flow: "drum", "silo" or "incline" (geometry.kind)."""
        return self.geometry.kind

    def make_geometry(self):
        """The :class:`~drumflow.geometry.Geometry` of the run (SI, lab frame; the incline's frame is
        the slope's: x down the slope, z normal to the base)."""
        from ..geometry import Geometry

        g = self.geometry
        if g.kind == "silo":
            return Geometry.silo(g.width, g.height, g.outlet, self.beads.d_max, self.gravity)
        if g.kind == "incline":
            return Geometry.incline(g.length, g.angle_deg, self.beads.d_mean, g.height, self.gravity)
        return Geometry.drum(self.drum.radius, self.drum.omega, gravity=(0.0, -self.gravity))

    @property
    def fill(self) -> float:
        """Solid area fraction of the drum: total disk area over drum area (derived from beads.count)."""
        return self.beads.count * self.beads.mean_area / (math.pi * self.drum.radius**2)

    def to_dict(self) -> dict:
        """The nested sections (TOML layout); [geometry] only when not a drum, so that a drum's
        stored configuration and its config_hash are what they were before geometries existed."""
        out = dataclasses.asdict(self)
        geometry = out.pop("geometry")
        if geometry["kind"] != "drum":
            out["geometry"] = geometry
        for (section, key), absent in _ABSENT_MEANS.items():
            if out[section][key] == absent:
                del out[section][key]
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_toml(self) -> str:
        lines = [f"gravity = {self.gravity!r}", f"seed = {self.seed}", ""]
        sections = ["drum", "beads", "materials", "solver", "protocol"] + (["geometry"] if self.kind != "drum" else [])
        for section in sections:
            lines.append(f"[{section}]")
            part = getattr(self, section)
            for f in fields(part):
                lines.append(f"{f.name} = {toml_value(getattr(part, f.name))}")
            lines.append("")
        return "\n".join(lines)



#: Keys added after files were written, and the value a stored configuration without them was run with:
#: to_dict leaves them out at that value (a file's config_hash does not change with the key's arrival).
_ABSENT_MEANS = {("solver", "acceleration"): "none", ("solver", "lanes"): 1, ("solver", "interfaces"): "one"}
#: Keys whose default changed after files that lack them were written: a stored configuration without
#: the key was run with this value.  Unlike _ABSENT_MEANS, to_dict keeps them (every configuration
#: written since the key's arrival holds it, and its config_hash with it).
_ABSENT_IN_OLD_FILES = {("solver", "interleave"): 1}


def toml_value(value) -> str:
    """A config value written as TOML (booleans and strings differ from Python's repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


_SECTIONS = {
    "drum": DrumConfig,
    "beads": BeadConfig,
    "materials": MaterialConfig,
    "solver": SolverConfig,
    "protocol": ProtocolConfig,
    "geometry": GeometryConfig,
}


def _paper() -> SimConfig:
    return SimConfig()


def _quick() -> SimConfig:
    # ~1400 beads in a 20 cm drum (about half full): same beads and materials, a few minutes end to end.
    return SimConfig(
        drum=DrumConfig(diameter=0.20, rpm=6.0),
        beads=BeadConfig(count=1400),
        protocol=ProtocolConfig(settle_time=2.0, transient_turns=0.5, record_turns=0.5, frames=100),
    )


def _silo() -> SimConfig:
    # 1000 paper beads in a silo 10 cm wide (about 30 d) with a 2 cm outlet (about 6 d): the heap
    # stands about 12 cm high; discharge at about 350 beads/s, so 3 s of transient turn it over
    return SimConfig(
        beads=BeadConfig(count=1000),
        protocol=ProtocolConfig(settle_time=1.5, frames=100),
        geometry=GeometryConfig(kind="silo", record_time=4.0),
    )


def _incline() -> SimConfig:
    # 600 paper beads on a periodic plane 40 d long (a layer about 17 d thick), at 24 degrees: above
    # h_stop for mu = 0.4 disks, a steady dense flow within a few seconds
    return SimConfig(
        beads=BeadConfig(count=600),
        protocol=ProtocolConfig(settle_time=1.5, frames=100),
        geometry=GeometryConfig(kind="incline", height=0.30, transient_time=4.0),
    )


PRESETS = {"paper": _paper, "quick": _quick, "silo": _silo, "incline": _incline}


def preset(name: str) -> SimConfig:
    """The named preset configuration.

    Parameters
    ----------
    name : str
        ``"paper"`` (the paper's drum), ``"quick"`` (a small drum for demos and tests), ``"silo"``
        (a small silo with re-injection) or ``"incline"`` (a periodic inclined plane).

    Returns
    -------
    SimConfig
        A fresh, validated configuration (SI units).

    Raises
    ------
    DrumflowError
        When ``name`` is not a preset (the message lists the allowed names).
    """
    try:
        return PRESETS[name]()
    except KeyError:
        raise DrumflowError(
            f"config: preset = {name!r} is unknown: allowed {sorted(PRESETS)}"
        ) from None


def config_from_dict(data: dict, base: SimConfig | None = None, *, stored: bool = False) -> SimConfig:
    """Build a config from nested dicts (TOML layout), on top of ``base``.

    stored: the configuration a file holds (its run's), where a key added after the file was
    written takes the value the run had (_ABSENT_MEANS), not today's default."""
    base = base or SimConfig()
    if not isinstance(data, dict):
        raise DrumflowError("config: the top level must be a table")
    if stored:
        data = dict(data)
        for (section, key), absent in (_ABSENT_MEANS | _ABSENT_IN_OLD_FILES).items():
            part = data.get(section, {})
            if isinstance(part, dict) and key not in part:
                data[section] = {**part, key: absent}
    top = {}
    sections = {}
    fill = None
    for key, value in data.items():
        if key in _SECTIONS:
            if not isinstance(value, dict):
                raise DrumflowError(f"config: [{key}] must be a table, got {value!r}")
            known = {f.name for f in fields(_SECTIONS[key])} | ({"fill"} if key == "beads" else set())
            for sub in value:
                if sub not in known:
                    raise DrumflowError(
                        f"config: {key}.{sub} is an unknown key: allowed {sorted(known)}"
                    )
            if key == "beads" and "fill" in value:  # derived: sets count (docs/formats.md)
                value = dict(value)
                fill = value.pop("fill")
                if "count" in value:
                    raise DrumflowError("config: beads.count and beads.fill are both given: give one "
                                        "(fill sets count from the drum and the diameters)")
            sections[key] = replace(getattr(base, key), **value)
        elif key in ("gravity", "seed"):
            top[key] = value
        elif key == "preset":
            continue
        else:
            allowed = sorted(list(_SECTIONS) + ["gravity", "seed", "preset"])
            raise DrumflowError(f"config: {key} is an unknown key: allowed {allowed}")
    if fill is not None:
        beads = sections.get("beads", base.beads)
        drum = sections.get("drum", base.drum)
        sections["beads"] = replace(beads, count=count_for_fill(fill, drum.diameter, beads))
    return replace(base, **sections, **top)


def read_toml(path: str | Path) -> dict:
    """The tables of a TOML file; an unreadable or invalid one is refused naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DrumflowError(f"{path}: cannot read config: {exc.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DrumflowError(f"{path}: not valid TOML: {exc}") from None


def load_config(path: str | Path | None = None, *, preset_name: str | None = None,
                allow_study: bool = False) -> SimConfig:
    """Load a TOML configuration on top of a preset.

    Parameters
    ----------
    path : str or Path, optional
        The TOML file (layout of ``drumflow config``, docs/formats.md); None gives the preset alone.
    preset_name : str, optional
        The preset under the file's keys; default the file's ``preset = "..."``, else ``"paper"``.
    allow_study : bool
        Accept (and leave to the caller) a ``[study]`` table, which only sweeps read.

    Returns
    -------
    SimConfig
        The validated configuration (SI units).

    Raises
    ------
    DrumflowError
        One line naming the file and the key at fault, with the allowed range.
    """
    if path is None:
        return preset(preset_name or "paper")
    path = Path(path)
    data = read_toml(path)
    if "study" in data:
        if not allow_study:
            raise DrumflowError(f"{path}: [study] is read by drumflow sweep and reproduce only; "
                                "remove it to simulate one run")
        data = {k: v for k, v in data.items() if k != "study"}
    name = preset_name or data.get("preset", "paper")
    if not isinstance(name, str):
        raise DrumflowError(f"{path}: config: preset = {name!r} has the wrong type: expected a string, "
                            f"allowed {sorted(PRESETS)}")
    try:
        return config_from_dict(data, preset(name))
    except DrumflowError as exc:
        raise DrumflowError(f"{path}: {exc}") from None


def with_overrides(cfg: SimConfig, **overrides) -> SimConfig:
    """A copy of a configuration with some keys changed.

    Parameters
    ----------
    cfg : SimConfig
        The configuration to start from (left unchanged).
    **overrides
        Dotted keys and their values, e.g. ``with_overrides(cfg, **{"solver.dt": 5e-4})``; a value
        of None is ignored.

    Returns
    -------
    SimConfig
        The new, validated configuration.

    Raises
    ------
    DrumflowError
        When a key is unknown or a value out of its range (the message names both).
    """
    data: dict[str, dict] = {}
    top = {}
    for key, value in overrides.items():
        if value is None:
            continue
        if "." in key:
            section, sub = key.split(".", 1)
            data.setdefault(section, {})[sub] = value
        else:
            top[key] = value
    return config_from_dict({**data, **top}, cfg)
