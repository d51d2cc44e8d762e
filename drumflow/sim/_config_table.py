"""The configuration keys, described once: type, allowed range or choices, unit and meaning of each.

:mod:`drumflow.sim.config` refuses a value against this table (:func:`check`), and
:mod:`drumflow.presets` writes the comments of ``drumflow config`` and of the shipped preset files
from it (:meth:`Key.comment`): the range a user reads is the one enforced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..types import DrumflowError

__all__ = ["Key", "CONFIG_KEYS", "SECTIONS", "FILL_MAX", "check"]

FILL_MAX = 0.76  # a fill above it cannot fit: packing 0.80 in 95 % of the drum (SimConfig's check)


@dataclass(frozen=True)
class Key:
    """One configuration key: its type, what is allowed, its unit and a one-line meaning.

    A number is allowed in [lo, hi] (an open end with lo_open / hi_open, no bound where None); a
    string only one of ``choices``; a bool either.  ``allowed`` replaces the range in the comment
    where it depends on other keys (checked in config.py); ``also`` adds a condition to it.
    """

    kind: type
    meaning: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    allowed: str = ""
    also: str = ""

    def _bound(self, v) -> str:
        return str(v) if self.kind is int else f"{v:g}"

    def range_text(self) -> str:
        """The allowed interval, e.g. ``(0, 0.1]``."""
        left = "(" if (self.lo_open or self.lo is None) else "["
        right = ")" if (self.hi_open or self.hi is None) else "]"
        lo = "-inf" if self.lo is None else self._bound(self.lo)
        hi = "inf" if self.hi is None else self._bound(self.hi)
        return f"{left}{lo}, {hi}{right}"

    def comment(self) -> str:
        """The one-line comment of the key in a configuration file: meaning (unit); allowed ..."""
        if self.allowed:
            allowed = self.allowed
        elif self.kind is bool:
            allowed = "true, false"
        elif self.choices:
            allowed = ", ".join(self.choices)
        else:
            allowed = self.range_text()
        unit = f" ({self.unit})" if self.unit else ""
        also = f", {self.also}" if self.also else ""
        return f"{self.meaning}{unit}; allowed {allowed}{also}"


# What each section means (the comment above its table).
SECTIONS = {
    "drum": "The drum: a circle turning about its centre, counter-clockwise for rpm > 0.",
    "beads": "The disks: diameters uniform in [d_min, d_max].",
    "materials": "Contact laws: Newton restitution and Coulomb friction, bead-bead and bead-wall.",
    "solver": "Moreau-Jean time stepping and the nonlinear Gauss-Seidel (NLGS) contact solver.",
    "protocol": "Fill, settle at rest, turn through the transient, then record frames evenly.",
    "geometry": "What the beads flow in: the drum (above), a silo or a periodic inclined plane (docs/method.md, "
                "\"Geometries\"); the silo and the incline count their transient and recording in seconds.",
}

_POSITIVE = dict(lo=0.0, lo_open=True)  # (0, inf)
_FRACTION = dict(lo=0.0, lo_open=True, hi=1.0)  # (0, 1]
_COUNT = dict(lo=1, hi=10_000_000)

#: Every key of a configuration, as "section.key" (or "gravity", "seed"); beads.fill is derived (it sets count).
CONFIG_KEYS: dict[str, Key] = {
    "gravity": Key(float, "gravity along -z", "m/s^2", **_POSITIVE),
    "seed": Key(int, "random seed of the packing", lo=0, hi=2**63 - 1),
    "drum.diameter": Key(float, "inner diameter", "m", **_POSITIVE),
    "drum.rpm": Key(float, "rotation speed, + counter-clockwise", "rpm", lo=-120.0, hi=120.0),
    "beads.count": Key(int, "number of disks", **_COUNT, also="and they must fit in the drum at packing 0.8"),
    "beads.d_min": Key(float, "smallest diameter", "m", **_POSITIVE),
    "beads.d_max": Key(float, "largest diameter", "m", **_POSITIVE, allowed="[d_min, drum radius)"),
    "beads.density": Key(float, "density", "kg/m^3", **_POSITIVE),
    "beads.fill": Key(float, "solid area fraction of the drum (disk area / drum area), derived from count; give "
                             "fill instead of count to keep the drum equally full when the diameters change "
                             "(count = round(fill x drum area / mean disk area))", lo=0.0, lo_open=True, hi=FILL_MAX),
    "materials.restitution_bead": Key(float, "normal restitution between beads", lo=0.0, hi=1.0),
    "materials.restitution_wall": Key(float, "normal restitution bead-wall", lo=0.0, hi=1.0),
    "materials.friction_bead": Key(float, "Coulomb friction coefficient between beads", lo=0.0, hi=10.0),
    "materials.friction_wall": Key(float, "Coulomb friction coefficient bead-wall", lo=0.0, hi=10.0),
    "solver.dt": Key(float, "time step", "s", lo=0.0, lo_open=True, hi=0.1),
    "solver.theta": Key(float, "theta of the theta-method", **_FRACTION),
    "solver.tolerance": Key(float, "NLGS stops when the RMS impulse change between sweeps over the RMS impulse is "
                                   "below it", **_FRACTION),
    "solver.criterion": Key(str, 'NLGS stopping rule: "impulse" (tolerance) or "velocity" (velocity_tolerance)',
                            choices=("impulse", "velocity")),
    "solver.velocity_tolerance": Key(float, "velocity rule: stop when the RMS change of the contacts' relative "
                                            "velocities over a sweep is below this", "sqrt(g d_mean)", **_FRACTION),
    "solver.max_iterations": Key(int, "NLGS sweep cap per step (steps that hit it are counted)", **_COUNT),
    "solver.alert": Key(float, "contact detection distance, as a fraction of d_min", **_FRACTION),
    "solver.relaxation": Key(float, "over-relaxation of the local update", lo=0.0, hi=2.0, lo_open=True,
                             hi_open=True),
    "solver.domains": Key(int, "groups of equal bead count along x swept in parallel (results depend on it, not "
                               "on threads)", lo=1, hi=256),
    "solver.threads": Key(int, "numba threads (0 = numba's default)", lo=0, hi=1024),
    "solver.order": Key(str, 'sweep order inside each domain: "list" (bead index) or "gravity" (from the top of '
                             "the pile down)", choices=("list", "gravity")),
    "solver.symmetric": Key(bool, "every second NLGS sweep runs backwards (symmetric Gauss-Seidel)"),
    "solver.interleave": Key(int, "each domain's sweep takes its contacts from this many stretches of the order in "
                                  "turn (4, the default: about 16 % less wall time per step on the paper drum than 1, "
                                  "straight through, at the same flow; docs/results.md 3a)", lo=1, hi=64),
    "solver.acceleration": Key(str, 'between NLGS sweeps: "anderson" (default), a step along the last change of the '
                                    "impulses (Anderson acceleration with a history of one; about half the sweeps, "
                                    'docs/results.md 3d), or "none", the plain sweeps', choices=("none", "anderson")),
    "solver.lanes": Key(int, "contacts solved at once by the sweep: 4, the default (vector arithmetic on four "
                             "contacts of four stretches, interleave 4 or more; about a fifth less wall time per "
                             "step on the paper drum, docs/results/performance.md 3j), or 1; the same sweep but "
                             "for rounding",
                        lo=1, hi=4, allowed="1, 4"),
    "solver.interfaces": Key(str, 'the contacts between two domains: "one" group swept after the domains on one '
                                  'thread (default), or "coloured", one group per boundary, alternate boundaries '
                                  "swept in parallel (it acts from 3 domains: with 2 there is one boundary; with many "
                                  "domains the faster of 2 threads sweeps more of them; "
                                  "on the paper drum 8 such domains were slower than the default's 2, "
                                  "docs/results/performance.md 3o)", choices=("one", "coloured")),
    "solver.guard_overlap": Key(float, "the run stops when an overlap or a bead's exit through the wall exceeds "
                                       "this fraction of d_min", **_FRACTION),
    "solver.guard_capped_share": Key(float, "the run stops when more than this share of the steps hit "
                                            "max_iterations", lo=0.0, hi=1.0),
    "protocol.settle_time": Key(float, "longest settling at rest", "s", lo=0.0, hi=1e4),
    "protocol.settle_speed": Key(float, "settling ends when every bead is slower than this", "m/s", **_POSITIVE),
    "protocol.transient_turns": Key(float, "drum turns before recording starts", lo=0.0, hi=1e4),
    "protocol.record_turns": Key(float, "drum turns over which frames are recorded", lo=0.0, lo_open=True, hi=1e4),
    "protocol.frames": Key(int, "frames recorded, evenly spaced", **_COUNT),
    "geometry.kind": Key(str, 'the flow: "drum" (the [drum] section), "silo" (flat bottom, central outlet, beads '
                              're-injected at the top) or "incline" (periodic in x, a base of glued beads)',
                         choices=("drum", "silo", "incline")),
    "geometry.width": Key(float, "silo: distance between the side walls", "m", lo=0.0,
                          also="> 0 for a silo"),
    "geometry.height": Key(float, "silo: height of the side walls, where beads are re-injected; incline: the "
                                  "top of the region beads may reach", "m", lo=0.0, also="> 0 for a silo or incline"),
    "geometry.outlet": Key(float, "silo: width of the central outlet", "m", lo=0.0,
                           also="in (0, width - 2 d_max) for a silo"),
    "geometry.length": Key(float, "incline: periodic length along the slope (rounded to whole base beads)", "m",
                           lo=0.0, also="at least 4 base beads for an incline"),
    "geometry.angle_deg": Key(float, "incline: slope angle", "degree", lo=0.0, hi=90.0, hi_open=True),
    "geometry.transient_time": Key(float, "silo and incline: flow time before recording starts", "s", lo=0.0,
                                   hi=1e4),
    "geometry.record_time": Key(float, "silo and incline: flow time over which frames are recorded", "s", lo=0.0,
                                hi=1e4, also="> 0 for a silo or incline"),
}


def _type_ok(value: Any, kind: type) -> bool:
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, kind)


def check(key: str, value: Any) -> None:
    """Refuse a value of ``key`` (a name of :data:`CONFIG_KEYS`) of the wrong type, outside its range
    or not one of its choices, with a one-line :class:`DrumflowError` naming the key and what is allowed."""
    k = CONFIG_KEYS[key]
    if not _type_ok(value, k.kind):
        raise DrumflowError(f"config: {key} = {value!r} has the wrong type: expected {k.kind.__name__}")
    if k.kind in (int, float):
        if not math.isfinite(value):
            raise DrumflowError(f"config: {key} = {value!r} must be a finite number")
        lo_bad = k.lo is not None and (value <= k.lo if k.lo_open else value < k.lo)
        hi_bad = k.hi is not None and (value >= k.hi if k.hi_open else value > k.hi)
        if lo_bad or hi_bad:
            raise DrumflowError(f"config: {key} = {value!r} is out of range: allowed {k.range_text()}")
    if k.choices and value not in k.choices:
        allowed = ", ".join(repr(c) for c in k.choices)
        raise DrumflowError(f"config: {key} = {value!r} is not one of {allowed}")
