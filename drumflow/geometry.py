"""The flow's container: walls, periodicity and inflow, as one object every stage asks.

A container layer like :mod:`drumflow.types` (frozen dataclasses and pure functions of arrays, no
I/O, no stage imported).  Lab frame, SI.  The drum is one :class:`Arc`; the silo four
:class:`Segment` walls and a :class:`Reinjection`; the inclined plane a :class:`FixedBeads` base
and :class:`Periodic` x, simulated in the slope's frame (x down the slope, z normal to the base,
gravity tilted).  docs/method.md, "Geometries", draws the layout; docs/formats.md section 7 the
stored form.

Conventions
-----------
- A segment p0 -> p1 has the beads on its left (the walls of a container listed counter-clockwise
  around it); contacts are found on either side, clipping keeps the left half-plane.
- Gaps are centre distance minus radii (m): negative means overlap.
- The wall kinds number the rows of :meth:`Geometry.wall_table`, the simulator's wall bodies
  N, N + 1, ... (N beads): ``ARC``, ``SEGMENT``, ``DISK`` (one glued bead each).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import DrumflowError

__all__ = ["Arc", "Segment", "FixedBeads", "Periodic", "Reinjection", "Geometry", "KINDS",
           "ARC", "SEGMENT", "DISK", "WALL_COLUMNS"]

KINDS = ("drum", "silo", "incline", "custom")

#: wall kinds, the first column of :meth:`Geometry.wall_table`
ARC, SEGMENT, DISK = 0, 1, 2
#: columns of :meth:`Geometry.wall_table`: kind, (ax, az), (bx, bz), radius, omega
WALL_COLUMNS = ("kind", "ax", "az", "bx", "bz", "radius", "omega")


def _finite(label: str, *values) -> None:
    for v in values:
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise DrumflowError(f"geometry: {label} = {v!r} must be finite numbers (m)")


def _point(label: str, p) -> tuple[float, float]:
    a = np.asarray(p, dtype=float)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise DrumflowError(f"geometry: {label} = {p!r} must be 2 finite numbers (x, z) in m")
    return float(a[0]), float(a[1])


@dataclass(frozen=True)
class Arc:
    """A circular wall seen from inside (the drum): centre (m), radius (m), omega (rad/s, + CCW)."""

    center: tuple[float, float]
    radius: float
    omega: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", _point("arc.center", self.center))
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise DrumflowError(f"geometry: arc.radius = {self.radius!r} is out of range: allowed (0, inf) m")
        _finite("arc.omega", self.omega)


@dataclass(frozen=True)
class Segment:
    """A flat static wall from p0 to p1 (m); the beads are on its left going p0 -> p1."""

    p0: tuple[float, float]
    p1: tuple[float, float]

    def __post_init__(self):
        object.__setattr__(self, "p0", _point("segment.p0", self.p0))
        object.__setattr__(self, "p1", _point("segment.p1", self.p1))
        if self.p0 == self.p1:
            raise DrumflowError(f"geometry: segment {self.p0} -> {self.p1} has zero length")

    @property
    def inward_normal(self) -> tuple[float, float]:
        """Unit normal pointing to the beads' side (the left of p0 -> p1)."""
        dx, dz = self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]
        length = math.hypot(dx, dz)
        return -dz / length, dx / length


@dataclass(frozen=True, eq=False)
class FixedBeads:
    """Glued beads (a rough base or wall): centres (K, 2) m and radii (K,) m; they never move."""

    position: np.ndarray
    radius: np.ndarray

    def __post_init__(self):
        p = np.ascontiguousarray(self.position, dtype=float).reshape(-1, 2)
        r = np.ascontiguousarray(self.radius, dtype=float).reshape(-1)
        if p.shape[0] != r.shape[0]:
            raise DrumflowError(f"geometry: fixed beads have {p.shape[0]} positions and {r.shape[0]} radii")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r)) and np.all(r > 0)):
            raise DrumflowError("geometry: fixed beads need finite positions and radii in (0, inf) m")
        p.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "radius", r)


@dataclass(frozen=True)
class Periodic:
    """Periodic along x: x and x + length are the same place (m)."""

    x0: float
    length: float

    def __post_init__(self):
        if not (math.isfinite(self.x0) and math.isfinite(self.length) and self.length > 0):
            raise DrumflowError(f"geometry: periodic length = {self.length!r} is out of range: allowed (0, inf) m")

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """x brought into [x0, x0 + length)."""
        return self.x0 + np.mod(np.asarray(x, dtype=float) - self.x0, self.length)

    def image(self, dx: np.ndarray) -> np.ndarray:
        """The shortest periodic image of an x separation."""
        return dx - self.length * np.round(dx / self.length)


@dataclass(frozen=True)
class Reinjection:
    """Beads whose centre falls below z_exit go back in at the top (the silo's steady discharge).

    They are put, in bead order, into the first free slots of ``rows`` rows of slots from height
    z_slot down, spaced by ``spacing`` between x_min and x_max (a slot is free when no bead
    overlaps a bead of diameter ``spacing`` there; the top row is scanned first, left to right),
    with velocity (0, -speed) and no spin: no random draw, so a run stays deterministic.  A bead
    that finds no free slot waits below z_exit, at rest, for the next check.  SI: m, m/s.
    """

    z_exit: float
    z_slot: float
    x_min: float
    x_max: float
    spacing: float
    speed: float = 0.0
    rows: int = 4

    def __post_init__(self):
        _finite("reinjection", self.z_exit, self.z_slot, self.x_min, self.x_max, self.spacing, self.speed)
        if not (isinstance(self.rows, int) and self.rows >= 1):
            raise DrumflowError(f"geometry: reinjection rows = {self.rows!r} is out of range: allowed [1, inf)")
        if not self.z_slot > self.z_exit:
            raise DrumflowError(f"geometry: reinjection z_slot = {self.z_slot!r} must lie above z_exit = "
                                f"{self.z_exit!r}")
        if not (self.spacing > 0 and self.x_max - self.x_min >= self.spacing):
            raise DrumflowError(f"geometry: reinjection slots: spacing = {self.spacing!r} must be in "
                                f"(0, x_max - x_min = {self.x_max - self.x_min!r}] m")

    @property
    def slots(self) -> np.ndarray:
        """(S, 2) the slot centres, row by row from the top, left to right."""
        n = int(math.floor((self.x_max - self.x_min) / self.spacing))
        x = self.x_min + self.spacing * (np.arange(n) + 0.5)
        z = self.z_slot - self.spacing * np.arange(self.rows)
        return np.column_stack([np.tile(x, self.rows), np.repeat(z, n)])

    def reinject(self, position, velocity, spin, radius) -> np.ndarray:
        """Move the beads below z_exit into free slots (arrays changed in place); returns their indices."""
        fallen = np.flatnonzero(position[:, 1] < self.z_exit)
        if fallen.size == 0:
            return fallen
        slots = self.slots
        moved = []
        for sx, sz in slots:
            if len(moved) == fallen.size:
                break
            d2 = (position[:, 0] - sx) ** 2 + (position[:, 1] - sz) ** 2
            if np.all(d2 >= (radius + 0.5 * self.spacing) ** 2):
                b = fallen[len(moved)]
                position[b] = (sx, sz)
                velocity[b] = (0.0, -self.speed)
                spin[b] = 0.0
                moved.append(b)
        waiting = fallen[len(moved):]
        velocity[waiting] = 0.0  # no free slot: at rest until the next check
        spin[waiting] = 0.0
        return np.asarray(moved, dtype=np.int64)


def _segment_gap(px, pz, seg_a, seg_b):
    """Distance (m) from points to a segment, and the unit vector from the closest point to them."""
    ax, az = seg_a
    bx, bz = seg_b
    ex, ez = bx - ax, bz - az
    s = np.clip(((px - ax) * ex + (pz - az) * ez) / (ex * ex + ez * ez), 0.0, 1.0)
    dx = px - (ax + s * ex)
    dz = pz - (az + s * ez)
    return np.hypot(dx, dz)


@dataclass(frozen=True, eq=False)
class Geometry:
    """What the beads flow in: walls, periodicity, inflow and gravity (lab frame, SI).

    kind     : one of KINDS (what the analysis frame and the boundary conditions follow)
    arcs, segments, fixed : the walls (:class:`Arc`, :class:`Segment`, :class:`FixedBeads`)
    periodic : :class:`Periodic` x, or None
    inflow   : :class:`Reinjection`, or None
    gravity  : (g_x, g_z) m/s^2
    box      : (x_min, z_min, x_max, z_max) m, the region the beads can occupy (beads outside it
               by more than a bead diameter have escaped)
    params   : the numbers the geometry was built from (e.g. the silo's outlet), kept for reports
    """

    kind: str
    gravity: tuple[float, float]
    box: tuple[float, float, float, float]
    arcs: tuple[Arc, ...] = ()
    segments: tuple[Segment, ...] = ()
    fixed: FixedBeads | None = None
    periodic: Periodic | None = None
    inflow: Reinjection | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise DrumflowError(f"geometry: kind = {self.kind!r} is unknown: allowed {list(KINDS)}")
        object.__setattr__(self, "gravity", _point("gravity", self.gravity))
        b = tuple(float(v) for v in self.box)
        if len(b) != 4 or not all(math.isfinite(v) for v in b) or not (b[2] > b[0] and b[3] > b[1]):
            raise DrumflowError(f"geometry: box = {self.box!r} must be (x_min, z_min, x_max, z_max) with "
                                "x_max > x_min and z_max > z_min (m)")
        object.__setattr__(self, "box", b)
        object.__setattr__(self, "arcs", tuple(self.arcs))
        object.__setattr__(self, "segments", tuple(self.segments))
        if not (self.arcs or self.segments or self.fixed is not None):
            raise DrumflowError("geometry: no wall: give at least one arc, segment or fixed bead")
        if self.periodic is not None and self.arcs:
            raise DrumflowError("geometry: a periodic geometry cannot have an arc wall")
        object.__setattr__(self, "params", dict(self.params))

    # -- the three geometries of the package ---------------------------------------------------
    @classmethod
    def drum(cls, radius: float, omega: float = 0.0, gravity=(0.0, -9.81), center=(0.0, 0.0)) -> Geometry:
        """The rotating drum: one arc of radius (m) about center, turning at omega (rad/s)."""
        arc = Arc(center=center, radius=radius, omega=omega)
        c = arc.center
        return cls(kind="drum", gravity=gravity, arcs=(arc,),
                   box=(c[0] - radius, c[1] - radius, c[0] + radius, c[1] + radius),
                   params={"radius": float(radius)})

    @classmethod
    def silo(cls, width: float, height: float, outlet: float, d_max: float, g: float = 9.81) -> Geometry:
        """A flat-bottomed silo: walls at x = +-width/2 up to ``height``, the floor at z = 0 with a
        central outlet of width ``outlet`` (m); beads that fall 4 d_max below the floor are
        re-injected in a row just under the top (d_max: the largest bead diameter, m)."""
        for name, v in (("width", width), ("height", height), ("outlet", outlet), ("d_max", d_max)):
            if not (math.isfinite(v) and v > 0):
                raise DrumflowError(f"geometry: silo.{name} = {v!r} is out of range: allowed (0, inf) m")
        if not outlet < width - 2.0 * d_max:
            raise DrumflowError(f"geometry: silo.outlet = {outlet!r} is out of range: allowed (0, width - 2 "
                                f"d_max = {width - 2 * d_max!r}) m")
        w, o = 0.5 * width, 0.5 * outlet
        segments = (Segment((-w, height), (-w, 0.0)), Segment((-w, 0.0), (-o, 0.0)),
                    Segment((o, 0.0), (w, 0.0)), Segment((w, 0.0), (w, height)))
        spacing = 1.1 * d_max
        # injected at the speed of a fall from one slot spacing, so that a row clears its slots quickly
        inflow = Reinjection(z_exit=-4.0 * d_max, z_slot=height - 0.6 * spacing, x_min=-w, x_max=w,
                             spacing=spacing, speed=math.sqrt(2.0 * g * spacing), rows=4)
        return cls(kind="silo", gravity=(0.0, -g), segments=segments, inflow=inflow,
                   box=(-w, -4.0 * d_max, w, height),
                   params={"width": float(width), "height": float(height), "outlet": float(outlet)})

    @classmethod
    def incline(cls, length: float, angle_deg: float, base_diameter: float, height: float,
                g: float = 9.81) -> Geometry:
        """A periodic inclined plane in its own frame: x down the slope over ``length`` (m), z normal
        to it; the base a row of touching glued beads of diameter base_diameter (m) centred on
        z = 0; gravity g (sin a, -cos a).  height: the top of the region beads can reach (m)."""
        if not (math.isfinite(angle_deg) and 0.0 <= angle_deg < 90.0):
            raise DrumflowError(f"geometry: incline.angle_deg = {angle_deg!r} is out of range: allowed [0, 90)")
        n = int(round(length / base_diameter))
        if n < 4:
            raise DrumflowError(f"geometry: incline.length = {length!r} is out of range: allowed at least 4 "
                                f"base beads ({4 * base_diameter!r} m)")
        length = n * base_diameter  # a whole number of base beads, so the base is periodic too
        x = base_diameter * (np.arange(n) + 0.5)
        fixed = FixedBeads(np.column_stack([x, np.zeros(n)]), np.full(n, 0.5 * base_diameter))
        a = math.radians(angle_deg)
        return cls(kind="incline", gravity=(g * math.sin(a), -g * math.cos(a)), fixed=fixed,
                   periodic=Periodic(0.0, length), box=(0.0, -0.5 * base_diameter, length, height),
                   params={"length": float(length), "angle_deg": float(angle_deg),
                           "base_diameter": float(base_diameter)})

    def settling(self) -> Geometry:
        """The geometry a fill settles in before the flow starts: the silo with its outlet closed
        (and no re-injection), the incline level (gravity normal to the base), the drum itself."""
        if self.kind == "silo":
            o = 0.5 * float(self.params["outlet"])
            return replace(self, segments=self.segments + (Segment((-o, 0.0), (o, 0.0)),), inflow=None)
        if self.kind == "incline":
            return replace(self, gravity=(0.0, -self.g))
        return self

    # -- what the stages ask ------------------------------------------------------------------
    @property
    def g(self) -> float:
        """Magnitude of gravity (m/s^2)."""
        return float(math.hypot(*self.gravity))

    @property
    def n_walls(self) -> int:
        """Wall bodies of the simulator: arcs, segments, glued beads."""
        return len(self.arcs) + len(self.segments) + (0 if self.fixed is None else self.fixed.radius.size)

    def wall_table(self, omega: float | None = None) -> np.ndarray:
        """(n_walls, 7) float rows (kind, ax, az, bx, bz, radius, omega), WALL_COLUMNS: an arc
        (centre, -, radius, omega), a segment (p0, p1), a glued bead (centre, -, radius).
        omega, when given, replaces every arc's (the drum turned on after settling)."""
        rows = []
        for a in self.arcs:
            rows.append((ARC, a.center[0], a.center[1], 0.0, 0.0, a.radius, a.omega if omega is None else omega))
        for s in self.segments:
            rows.append((SEGMENT, s.p0[0], s.p0[1], s.p1[0], s.p1[1], 0.0, 0.0))
        if self.fixed is not None:
            for (x, z), r in zip(self.fixed.position, self.fixed.radius, strict=True):
                rows.append((DISK, x, z, 0.0, 0.0, r, 0.0))
        return np.ascontiguousarray(np.array(rows, dtype=float).reshape(-1, len(WALL_COLUMNS)))

    @property
    def period(self) -> float:
        """The periodic length along x (m), 0 when not periodic."""
        return 0.0 if self.periodic is None else float(self.periodic.length)

    @property
    def torque_center(self) -> tuple[float, float]:
        """The point the wall torque is taken about: the first arc's centre, else the origin."""
        return self.arcs[0].center if self.arcs else (0.0, 0.0)

    def wall_gaps(self, position, radius) -> np.ndarray:
        """(N, n_walls) gap (m) of each bead to each wall (negative: overlap), periodic images
        taken; an arc's gap is measured from inside."""
        p = np.asarray(position, dtype=float)
        r = np.asarray(radius, dtype=float)
        out = np.empty((p.shape[0], self.n_walls))
        k = 0
        for a in self.arcs:
            out[:, k] = a.radius - np.hypot(p[:, 0] - a.center[0], p[:, 1] - a.center[1]) - r
            k += 1
        for s in self.segments:
            out[:, k] = _segment_gap(p[:, 0], p[:, 1], s.p0, s.p1) - r
            k += 1
        if self.fixed is not None:
            for (x, z), rf in zip(self.fixed.position, self.fixed.radius, strict=True):
                dx = p[:, 0] - x
                if self.periodic is not None:
                    dx = self.periodic.image(dx)
                out[:, k] = np.hypot(dx, p[:, 1] - z) - r - rf
                k += 1
        return out

    def escaped(self, position, radius) -> np.ndarray:
        """How far (m) each bead lies outside the geometry: beyond an arc, or outside the box
        (x ignored when periodic, and the bottom where beads fall out to be re-injected) by more
        than its diameter; 0 inside."""
        p = np.asarray(position, dtype=float)
        r = np.asarray(radius, dtype=float)
        out = np.zeros(p.shape[0])
        for a in self.arcs:
            out = np.maximum(out, np.hypot(p[:, 0] - a.center[0], p[:, 1] - a.center[1]) + r - a.radius)
        if not self.arcs:
            x0, z0, x1, z1 = self.box
            lo = np.maximum(z0 - p[:, 1], 0.0) if self.inflow is None else np.zeros(p.shape[0])
            hi = np.maximum(p[:, 1] - z1, 0.0)
            if self.periodic is None:
                lo = np.maximum(lo, x0 - p[:, 0])
                hi = np.maximum(hi, p[:, 0] - x1)
            out = np.maximum(out, np.maximum(lo, hi) - 2.0 * r)
            if self.inflow is not None:  # fallen out, waiting to be re-injected
                out[p[:, 1] < self.inflow.z_exit] = 0.0
        return np.maximum(out, 0.0)

    @property
    def max_wall_speed(self) -> float:
        """The fastest wall point (m/s): |omega| R of the arcs."""
        return max((abs(a.omega) * a.radius for a in self.arcs), default=0.0)

    # -- stored form (docs/formats.md section 7) -----------------------------------------------
    def to_dict(self) -> dict:
        """Plain lists and numbers (JSON), read back by :meth:`from_dict`."""
        out = {"kind": self.kind, "gravity": list(self.gravity), "box": list(self.box),
               "arcs": [{"center": list(a.center), "radius": a.radius, "omega": a.omega} for a in self.arcs],
               "segments": [[list(s.p0), list(s.p1)] for s in self.segments],
               "params": self.params}
        if self.fixed is not None:
            out["fixed"] = {"position": self.fixed.position.tolist(), "radius": self.fixed.radius.tolist()}
        if self.periodic is not None:
            out["periodic"] = {"x0": self.periodic.x0, "length": self.periodic.length}
        if self.inflow is not None:
            i = self.inflow
            out["inflow"] = {"z_exit": i.z_exit, "z_slot": i.z_slot, "x_min": i.x_min, "x_max": i.x_max,
                             "spacing": i.spacing, "speed": i.speed, "rows": i.rows}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> Geometry:
        """Inverse of :meth:`to_dict`; a bad entry is refused naming it."""
        if not isinstance(data, dict):
            raise DrumflowError("geometry: expected a table of kind, gravity, box and walls")
        try:
            fixed = data.get("fixed")
            periodic = data.get("periodic")
            inflow = data.get("inflow")
            return cls(
                kind=str(data.get("kind", "custom")), gravity=tuple(data.get("gravity", (0.0, -9.81))),
                box=tuple(data["box"]),
                arcs=tuple(Arc(tuple(a["center"]), float(a["radius"]), float(a.get("omega", 0.0)))
                           for a in data.get("arcs", ())),
                segments=tuple(Segment(tuple(p0), tuple(p1)) for p0, p1 in data.get("segments", ())),
                fixed=None if fixed is None else FixedBeads(np.asarray(fixed["position"]), np.asarray(fixed["radius"])),
                periodic=None if periodic is None else Periodic(float(periodic["x0"]), float(periodic["length"])),
                inflow=None if inflow is None else Reinjection(**{k: (int(v) if k == "rows" else float(v))
                                                                  for k, v in inflow.items()}),
                params=dict(data.get("params", {})))
        except KeyError as exc:
            raise DrumflowError(f"geometry: missing entry {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, DrumflowError):
                raise
            raise DrumflowError(f"geometry: bad entry: {exc}") from None

    @classmethod
    def from_json(cls, text: str) -> Geometry:
        return cls.from_dict(json.loads(text))
