"""LMGC90's text output: ``drumflow import --format lmgc90`` (docs/formats.md, section 7).

LMGC90 (the contact-dynamics code of the paper) writes, per saved step, ``OUTBOX/DOF.OUT.<n>``:
a header ``$steps <N> time= <t>`` and then one block per body,

    $bdyty
     RBDY2  <id>
    $nodty
     NO3xx  1  X(1)= <x>  X(2)= <y>  X(3)= <rot>
               V(1)= <vx>  V(2)= <vy>  V(3)= <spin>
    $$$$$$

with Fortran ``D`` exponents, X the displacement from the body's reference position and V its
velocity (V(3) the spin).  The reference positions (``coo1= coo2=`` of each body's ``$nodty``) and
the radii (``byrd=`` of its first ``DISKx`` contactor) are in the bodies file ``BODIES.DAT`` (or
``BODIES.OUT``), bodies numbered from 1 in file order.  Several DOF.OUT files are read in the order
of their number.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..types import Drum, DrumflowError
from ._common import fail, require_file, unit_system
from ._ingest import Particles, ingest
from ._options import Option, OptionError
from .h5md import H5MDRun

__all__ = ["import_lmgc90", "read_bodies", "Body"]

_NUMBER = r"([-+]?[0-9]*\.?[0-9]+(?:[EeDd][-+]?[0-9]+)?)"
_FIELD = re.compile(r"\b(coo[123]|byrd|[XV]\([123]\))=\s*" + _NUMBER)
_STEPS = re.compile(r"\$steps\s+(\d+)\s+time=\s*" + _NUMBER)


def _float(text: str) -> float:
    return float(text.replace("D", "E").replace("d", "e"))


@dataclass(frozen=True)
class Body:
    """One body of an LMGC90 bodies file: its radius (first DISKx ``byrd=``) and reference position (coo1, coo2)."""

    radius: float
    reference: tuple[float, float]


def read_bodies(path) -> dict[int, Body]:
    """Body number (from 1, in file order) -> :class:`Body`, from an LMGC90 ``BODIES.DAT``/``BODIES.OUT``."""
    path = Path(path)
    require_file(path, "an LMGC90 bodies file")
    bodies: dict[int, Body] = {}
    number, radius, ref = 0, None, None

    def close():
        if number and radius is not None:
            bodies[number] = Body(radius, ref if ref is not None else (0.0, 0.0))

    with open(path, encoding="latin-1") as fh:
        for line_no, line in enumerate(fh, start=1):
            s = line.strip()
            if s.startswith("$bdyty"):
                close()
                number, radius, ref = number + 1, None, None
                continue
            values = dict((k, v) for k, v in _FIELD.findall(s))
            try:
                if "coo1" in values and ref is None:
                    ref = (_float(values["coo1"]), _float(values.get("coo2", "0")))
                if s.startswith("DISKx") and "byrd" in values and radius is None:
                    radius = _float(values["byrd"])
            except ValueError:
                raise fail(f"{path}:{line_no}", "a number that is not one") from None
    close()
    if not bodies:
        raise fail(path, "holds no body with a DISKx contactor (byrd=); is it an LMGC90 BODIES.DAT?")
    return bodies


def read_bodies_radii(path) -> dict[int, float]:
    """Body number -> radius (file units), from an LMGC90 bodies file (see :func:`read_bodies`)."""
    return {k: b.radius for k, b in read_bodies(path).items()}


def _number(path: Path) -> int:
    found = re.findall(r"\d+", path.name)
    return int(found[-1]) if found else -1


def _dof_frame(path: Path) -> tuple[int, float, np.ndarray, np.ndarray, np.ndarray]:
    """(step, time, ids, X (n, 3), V (n, 3)) of one DOF.OUT file."""
    require_file(path, "an LMGC90 DOF.OUT file")
    step = time = None
    ids, X, V = [], [], []
    current = None
    with open(path, encoding="latin-1") as fh:
        for line_no, line in enumerate(fh, start=1):
            s = line.strip()
            m = _STEPS.search(s)
            if m:
                step, time = int(m.group(1)), _float(m.group(2))
                continue
            if s.startswith("RBDY2"):
                parts = s.split()
                try:
                    current = {"id": int(parts[1]), "X": [np.nan] * 3, "V": [np.nan] * 3}
                except (IndexError, ValueError):
                    raise fail(f"{path}:{line_no}", "RBDY2 without a body number") from None
                continue
            if current is not None:
                for key, value in _FIELD.findall(s):
                    if key[0] in "XV":
                        current[key[0]][int(key[2]) - 1] = _float(value)
                if s.startswith("$$$$$$"):
                    ids.append(current["id"])
                    X.append(current["X"])
                    V.append(current["V"])
                    current = None
    if step is None:
        raise fail(path, "no '$steps N time= T' header (is it an LMGC90 DOF.OUT file?)")
    if not ids:
        raise fail(path, "no RBDY2 body")
    X, V = np.array(X, float), np.array(V, float)
    for name, a in (("X", X), ("V", V)):
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise fail(path, f"body {ids[int(np.flatnonzero(bad)[0])]}: {name}(1..3) missing or not a number")
    return step, time, np.array(ids, np.int64), X, V


def import_lmgc90(src, out, drum: Drum, *, bodies=None, force: bool = False, units: str | None = None,
                  first_step: int | None = None, check_drum: bool = True) -> H5MDRun:
    """Import LMGC90's ``OUTBOX/DOF.OUT.*`` (2D rigid disks) into H5MD, with ``bodies`` (BODIES.DAT, needed:
    refused in one line when None) for the reference positions and radii.  units: the files' length and
    time units (si by default)."""
    if bodies is None:
        raise OptionError(None, Option("fmt", "lmgc90", api="import_lmgc90"), " needs the bodies file: ",
                          Option("bodies", "BODIES.DAT"), " (the radii and reference positions)")
    sources = sorted((Path(p) for p in ([src] if isinstance(src, (str, Path)) else src)), key=_number)
    if not sources:
        raise DrumflowError("import: no source file given")
    length, tscale = unit_system(units, sources[0])
    if first_step is not None and int(first_step) < 0:
        raise OptionError(None, Option("first_step", repr(first_step)), " is out of range: allowed [0, inf)")
    table = read_bodies(bodies)
    config = json.dumps({"source": [str(p) for p in sources], "format": "lmgc90", "units": units or "si",
                         "first_step": first_step, "bodies": str(bodies)})

    def frames() -> Iterator[Particles]:
        for path in sources:
            step, time, ids, X, V = _dof_frame(path)
            if first_step is not None and step < first_step:
                continue
            missing = [int(i) for i in ids if int(i) not in table]
            if missing:
                raise OptionError(path, f"body {missing[0]} is not in ", Option("bodies", str(bodies)))
            ref = np.array([table[int(i)].reference for i in ids])
            radius = np.array([table[int(i)].radius for i in ids])
            yield Particles(where=str(path), step=step, time=time * tscale, ids=ids,
                            position=(ref + X[:, :2]) * length, velocity=V[:, :2] * (length / tscale),
                            diameter=2.0 * radius * length, spin=V[:, 2] / tscale)

    return ingest(frames(), out, drum, config, force=force, check_drum=check_drum,
                  hint=(Option("units"), ", ", Option("bodies")), noun="disks")
