"""A ClosureResult as the fields file's flat names and back (docs/formats.md, section 4).

Each part's fields declare their file name (``nc``, with ``{r}`` = a 2D solve's representation),
unit and, for arrays, dims (drumflow.closure_results); this walks them. Scalars become global
attributes, arrays variables; the core variables psi_bin, psi_edges, F, G, F_count and the core
attributes K ... R2_G are write_fields' own. Names no part claims (a newer or foreign file) are
kept in ClosureResult.extra_scalars / extra_arrays, so that a file round-trips.
"""

from __future__ import annotations

import json
from dataclasses import fields as dc_fields
from typing import Any

import numpy as np

from ..closure_results import PARTS, STEP_NAMES, ClosureResult, Solve2DResult, StepStatus
from ..types import DrumflowError

__all__ = ["closure_to_flat", "closure_from_flat"]

_NAN = float("nan")
# the file's core closure attributes and variables (name, dims), which write_fields writes itself
CORE_SCALARS = ("K", "K_err", "nu_star", "nu_star_err", "R2_F", "R2_G")
CORE_ARRAYS = (("psi_bin", ("psi_bin",)), ("psi_edges", ("psi_edge",)), ("F", ("psi_bin",)),
               ("G", ("psi_bin",)), ("F_count", ("psi_bin",)))


def _flat_value(v):
    """A part's scalar as the file holds it: strings as they are, numbers (bools too) as float."""
    return v if isinstance(v, str) else float(v)


def _typed_value(kind: str, v, where: str):
    if kind == "str":
        return str(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        raise DrumflowError(f"closure scalar {where} = {v!r} is not a number") from None


def _flatten_part(part, scalars: dict, arrays: dict, units: dict, r: str | None = None) -> None:
    """Add ``part``'s fields under their file names; a nested tuple of solves under its own ``{r}``."""
    for f in dc_fields(part):
        md = f.metadata
        if "nested" in md:
            for sub in getattr(part, f.name):
                _flatten_part(sub, scalars, arrays, units, sub.representation)
            continue
        name = md["nc"].format(r=r) if r is not None else md["nc"]
        v = getattr(part, f.name)
        if "dims" in md:
            if v is not None and not md["top"]:
                arrays[name] = (md["dims"], np.asarray(v))
                if md["units"]:
                    units[name] = md["units"]
        else:
            scalars[name] = _flat_value(v)


def _part_from_flat(cls, scalars: dict, arrays: dict, r: str | None = None):
    """Build ``cls`` from the flat names it owns (removed from the dicts); None if none is there."""
    kw = {}
    for f in dc_fields(cls):
        md = f.metadata
        if "nested" in md:
            names = kw.get(md["nested"], "")
            subs = []
            for rep in [s for s in str(names).split(",") if s]:
                sub = _part_from_flat(Solve2DResult, scalars, arrays, rep)
                if sub is not None:
                    subs.append(sub)
            if subs:
                kw[f.name] = tuple(subs)
            continue
        name = md["nc"].format(r=r) if r is not None else md["nc"]
        if "dims" in md:
            if name in arrays:
                kw[f.name] = np.asarray(arrays.pop(name)[1])
        elif name in scalars:
            kind = "str" if isinstance(f.default, str) else "float"
            kw[f.name] = _typed_value(kind, scalars.pop(name), name)
    return cls(**kw) if kw else None


def closure_to_flat(result: ClosureResult) -> tuple[dict, dict, dict]:
    """(scalars, arrays, units) of ``result`` under the fields file's names: every part's fields,
    the step statuses (step_<name>, step_<name>_reason), the options as JSON (closure_options), then
    the extra entries; arrays as (dims, values), units of the arrays. The core variables psi_bin,
    psi_edges, F, G, F_count are not in ``arrays``."""
    scalars: dict[str, Any] = {}
    arrays: dict[str, tuple] = {}
    units: dict[str, str] = {}
    for attr, _cls in PARTS:
        part = getattr(result, attr)
        if part is not None:
            _flatten_part(part, scalars, arrays, units)
    for name in STEP_NAMES:
        if name in result.steps:
            st = result.steps[name]
            scalars[f"step_{name}"] = st.status
            if st.reason:
                scalars[f"step_{name}_reason"] = st.reason
    if result.options:
        scalars["closure_options"] = json.dumps(dict(result.options), sort_keys=True)
    for k, v in result.extra_scalars.items():
        scalars.setdefault(k, v)
    for k, v in result.extra_arrays.items():
        arrays.setdefault(k, (tuple(v[0]), np.asarray(v[1])))
    return scalars, arrays, units


def _steps_from_flat(sc: dict) -> dict[str, StepStatus]:
    """The step statuses a file records (removed from ``sc``); {} for a file without them."""
    steps = {}
    for name in STEP_NAMES:
        if f"step_{name}" in sc:
            steps[name] = StepStatus(str(sc.pop(f"step_{name}")), str(sc.pop(f"step_{name}_reason", "")))
    return steps


def closure_from_flat(*, K=_NAN, K_err=_NAN, nu_star=_NAN, nu_star_err=_NAN, psi_bin=None, psi_edges=None,
                      F=None, G=None, F_count=None, R2_F=_NAN, R2_G=_NAN, scalars=None, arrays=None) -> ClosureResult:
    """Rebuild a ClosureResult from the flat names of a fields file (the inverse of
    :func:`closure_to_flat`): the core attributes and variables as keywords, the other attributes
    in ``scalars``, the other variables in ``arrays`` (name -> (dims, values)); names no part
    claims stay in extra_scalars / extra_arrays. Raises DrumflowError on a value of the wrong kind."""
    sc = dict(scalars or {})
    ar = {k: (tuple(v[0]), np.asarray(v[1])) for k, v in dict(arrays or {}).items()}
    steps = _steps_from_flat(sc)
    # a file that records step statuses writes the core attributes (as NaN) even when their step
    # failed, and those placeholders belong to no part
    core = {"K": K, "K_err": K_err, "nu_star": nu_star, "nu_star_err": nu_star_err, "R2_F": R2_F, "R2_G": R2_G}
    for k in CORE_SCALARS:
        v = core[k]
        if k not in sc and not (steps and isinstance(v, float) and np.isnan(v)):
            sc[k] = v
    given = {"psi_bin": psi_bin, "psi_edges": psi_edges, "F": F, "G": G, "F_count": F_count}
    for k, dims in CORE_ARRAYS:
        if given[k] is not None:
            ar[k] = (dims, np.asarray(given[k]))
    options = {}
    if "closure_options" in sc:
        try:
            options = json.loads(sc.pop("closure_options"))
        except (TypeError, ValueError):
            raise DrumflowError("closure scalar closure_options is not valid JSON") from None
    parts = {attr: _part_from_flat(pcls, sc, ar) for attr, pcls in PARTS}
    return ClosureResult(steps=steps, options=options, extra_scalars=sc, extra_arrays=ar, **parts)
