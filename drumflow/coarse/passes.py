"""The passes over a set of runs, wired once for the API and the pipeline (docs/method.md,
"Coarse-graining" and "Error bars").

1. surface pass, per run (:func:`~.axes.surface_density`), merged: the analysis axes;
2. field pass, per run (:func:`~.field_pass.accumulate_run`), merged: the fields;
3. for ``temperature="local"`` only, the temperature pass per run.

Each pass runs its runs as tasks of ``map_fn(fn, *iterables) -> list`` (serially by default;
a sweep passes a dask map), and the per-run results are merged exactly (Chan et al.) in the
order of the runs, so the fields do not depend on where the tasks ran.  A run is given either
as a Run-like object or as anything ``open_run`` turns into one (a trajectory path, in the
pipeline): tasks then carry the path, not the frames.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields as dataclass_fields
from functools import reduce

import numpy as np

from drumflow.types import TEMPERATURES, AnalysisOptions, DrumflowError, Fields

from ._validate import run_label
from .axes import grid_from_density, mean_diameter, surface_density
from .field_pass import accumulate_local_temperature, accumulate_run, fields_from_accumulators, subset_fields

__all__ = ["CoarseGrained", "coarse_grain", "coarse_grain_runs"]


@dataclass(frozen=True, eq=False)
class CoarseGrained:
    """The fields of all runs, and the fields of all but one subset for each subset.

    fields        : Fields of every frame of every run
    leave_one_out : Fields without subset k, for each k (their jackknife gives the error bars;
                    () when there are none: no time blocks asked, local temperature, too few frames)
    subsets       : "time blocks" (of one run), "packings" (the runs) or ""
    """

    fields: Fields
    leave_one_out: tuple[Fields, ...] = ()
    subsets: str = ""


def coarse_grain(runs, options: AnalysisOptions | Mapping | None = None, *, progress=False, snapshot_frame=-1,
                 **overrides) -> Fields:
    """Coarse-grain runs sharing one drum, silo or incline (``run.geometry``) into Fields.

    docs/method.md, "Coarse-graining" and "Geometries beyond the drum"; paper units.

    Parameters
    ----------
    runs : Run or sequence of Run
        A Run-like object (``drum``, ``diameter`` (N,) in m, ``frames()``, optionally ``geometry``)
        or a sequence of them.
    options : AnalysisOptions, mapping or None
        How to coarse-grain (None: the defaults): ``theta_deg`` (None measures the free-surface
        slope), ``threshold`` (flowing where vx > threshold, sqrt(g d)), ``cell`` (units of d),
        ``temperature`` ("paper": cell mean subtracted; "local": bilinear mean at the bead). Its
        ``velocity`` and ``time_blocks`` are the files' (:func:`drumflow.io.read_trajectory`
        chooses a run's velocity; the pipeline's error bars use the blocks): unused here.
    progress : bool
        Show a progress bar for each pass over each run.
    snapshot_frame : int or None
        Frame of the first run kept as ``Fields.snapshot`` (None for none).
    **overrides
        Options on top of ``options`` (e.g. ``cell=2.0``, ``temperature="local"``).

    Returns
    -------
    Fields
        The fields of all the runs together, on the analysis axes, paper units.

    Raises
    ------
    DrumflowError
        For an unknown option or a value out of its range, and for runs that cannot be
        coarse-grained together.
    """
    known = [f.name for f in dataclass_fields(AnalysisOptions)]
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise DrumflowError(f"coarse_grain: unknown option {unknown[0]!r}; known: {', '.join(known)}")
    # the overrides are checked by the passes themselves (their messages name the keyword)
    opts = {**AnalysisOptions.make(options).to_dict(), **overrides}
    if isinstance(runs, (str, bytes)) or not hasattr(runs, "__iter__"):
        runs = [runs]
    return coarse_grain_runs(runs, theta_deg=opts["theta_deg"], threshold=opts["threshold"], cell=opts["cell"],
                             temperature=opts["temperature"], progress=progress, snapshot_frame=snapshot_frame).fields


def coarse_grain_runs(runs: Sequence, *, open_run: Callable | None = None, theta_deg=None, threshold=0.2,
                      cell=1.0, temperature="paper", snapshot_frame=-1, time_blocks: int = 0,
                      map_fn: Callable | None = None, merge: Callable | None = None,
                      progress=False) -> CoarseGrained:
    """The passes over ``runs``, with the leave-one-out fields of its subsets.

    open_run    : item -> Run-like (picklable for a dask map); None when the items are runs
    time_blocks : for one run with the paper's temperature, also the fields without each of
                  that many consecutive blocks of frames; for several runs (any value >= 1),
                  the fields without each run
    map_fn      : map of the per-run tasks (serial by default; progress bars only then)
    merge       : merge(a, b) of two accumulators (default ``a.merge(b)``)
    Other arguments as for :func:`coarse_grain`.
    """
    items = list(runs)
    if not items:
        raise DrumflowError("coarse_grain: no runs given")
    if temperature not in TEMPERATURES:
        raise DrumflowError(f"temperature {temperature!r} must be one of {TEMPERATURES}")
    if not np.isfinite(threshold):
        raise DrumflowError(f"threshold {threshold!r} must be a finite number (sqrt(g d))")
    n = len(items)
    opener = open_run or _as_is
    bars = [bool(progress and map_fn is None)] * n
    map_fn, merge = map_fn or _serial_map, merge or _merge
    opened = [opener(item) for item in items]  # every run opened and checked before any pass starts
    d_mean = mean_diameter(opened)
    labels = [run_label(run, k) for k, run in enumerate(opened)]
    blocks = [int(time_blocks) if n == 1 and temperature == "paper" else 0] * n
    densities = map_fn(_surface_pass, [opener] * n, items, labels, [d_mean] * n, bars, blocks)
    # each subset's density, taken before the merge (which empties the blocks and grows the first)
    subset_densities = list(densities[0].blocks) if n == 1 else [copy.copy(d) for d in densities]
    grid = grid_from_density(reduce(merge, densities), theta_deg=theta_deg, cell=cell)
    snapshots = [snapshot_frame if k == 0 else None for k in range(n)]
    accs = map_fn(_field_pass, [opener] * n, items, labels, [grid] * n, snapshots, bars, blocks, [threshold] * n)
    leave_one_out, kind = (), ""
    if temperature == "paper" and time_blocks:
        parts = accs[0].blocks if n == 1 else accs
        if len(parts) >= 2 and len(parts) == len(subset_densities):
            leave_one_out = tuple(subset_fields(a, grid, dk, threshold=threshold)
                                  for a, dk in _leave_one_out(parts, subset_densities))
            kind = "time blocks" if n == 1 else "packings"
    acc = reduce(merge, accs)
    local = None
    if temperature == "local":
        local = reduce(merge, map_fn(_temperature_pass, [opener] * n, items, labels, [grid] * n, [acc] * n, bars))
    fields = fields_from_accumulators(acc, grid, threshold=threshold, local_temperature=local)
    return CoarseGrained(fields, leave_one_out, kind)


def _as_is(run):
    return run


def _serial_map(fn, *iterables) -> list:
    return [fn(*a) for a in zip(*iterables)]


def _merge(a, b):
    return a.merge(b)


def _surface_pass(open_run, item, label, d_mean, progress, blocks):
    return surface_density(open_run(item), d_mean, label=label, progress=progress, blocks=blocks)


def _field_pass(open_run, item, label, grid, snapshot_frame, progress, blocks, threshold):
    return accumulate_run(open_run(item), grid, snapshot_frame=snapshot_frame, progress=progress, label=label,
                          blocks=blocks, threshold=threshold)


def _temperature_pass(open_run, item, label, grid, acc, progress):
    return accumulate_local_temperature(open_run(item), grid, acc, progress=progress, label=label)


def _leave_one_out(accs, densities):
    """(accumulator, density) of all subsets but k, for each k (copies: the inputs are kept)."""
    for k in range(len(accs)):
        acc = reduce(lambda a, b: a.merge(b), [a.copy() for j, a in enumerate(accs) if j != k])
        dens = reduce(lambda a, b: a.merge(b), [copy.copy(d) for j, d in enumerate(densities) if j != k])
        yield acc, dens
