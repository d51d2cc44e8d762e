"""The pipeline's wiring: simulate to a file, coarse-grain files, run the closure, report.

The stages (``sim``, ``coarse``, ``closure``, ``plots``) never import each other;
this module and ``drumflow.io`` join them.  The CLI verbs and the sweep (serial or
on dask workers) call the same functions here, so that ``drumflow analyze`` and a
sweep give the same fields from the same trajectories.

Each function takes paths and small frozen options and returns a plain result.
Existing outputs are never overwritten unless ``force``; an interrupted simulation
resumes from the checkpoint kept in its own trajectory file.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass, replace
from functools import reduce
from pathlib import Path
from typing import Callable, Sequence

from .types import DrumflowError

__all__ = ["AnalysisOptions", "simulate_to_file", "run_is_complete", "coarse_grain_files",
           "fields_options", "analyze_files", "report_files", "closure_file", "ClosureIncomplete"]

CHECKPOINT_EVERY = 10  # frames between checkpoints (and after settling, and at the end)
TEMPERATURES = ("paper", "local")
VELOCITIES = ("end", "step_mean")


@dataclass(frozen=True)
class AnalysisOptions:
    """How trajectories are coarse-grained (every option of ``drumflow analyze``).

    theta_deg   : free-surface slope (deg) to use; None measures it from the data
    threshold   : flowing phase where vx > threshold (sqrt(g d))
    cell        : cell side (units of d)
    temperature : "paper" (cell mean velocity subtracted) or "local" (mean velocity
                  interpolated at the bead)
    velocity    : bead velocity of a frame: "end" (end of the time step) or "step_mean"
                  (displacement over the step / dt, as the paper recorded; needs a
                  trajectory written by drumflow's simulator)
    """

    theta_deg: float | None = None
    threshold: float = 0.2
    cell: float = 1.0
    temperature: str = "paper"
    velocity: str = "end"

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

    def to_dict(self) -> dict:
        return asdict(self)


# -- simulation -------------------------------------------------------------------------------
def run_is_complete(path: Path) -> bool:
    """True when ``path`` holds a finished simulation (its checkpoint says so)."""
    from .io import read_checkpoint

    path = Path(path)
    if not path.exists():
        return False
    try:
        ck = read_checkpoint(path)
    except DrumflowError:
        return False
    return ck is not None and ck.attrs.get("phase") == "done"


def simulate_to_file(config, out, *, force: bool = False, resume: bool = False,
                     progress: bool = False, log=None) -> dict:
    """Run the drum protocol for ``config`` into the H5MD file ``out``.

    resume: continue an interrupted run from the checkpoint in ``out`` (its
    stored config is used; a finished run is left untouched).
    Returns the run summary (fill, NLGS statistics, overlaps, timing).
    """
    from .io import TrajectoryWriter, read_checkpoint
    from .sim import Simulation, simulate

    out = Path(out)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    if resume and out.exists():
        ck = read_checkpoint(out)
        if ck is None:
            raise DrumflowError(f"{out}: has no checkpoint to resume from (use --force to start again)")
        if ck.attrs.get("phase") == "done":
            log(f"{out}: run already complete, nothing to do")
            summary = ck.attrs.get("summary") or "{}"
            return json.loads(summary) if isinstance(summary, str) else dict(summary)
        sim = Simulation.from_checkpoint(ck.arrays, ck.attrs, progress=progress)
        writer = TrajectoryWriter(out, sim.drum, sim.diameter, append=True)
        if writer.n_frames > ck.n_frames:
            writer.truncate(ck.n_frames)
        log(f"{out}: resuming at t = {sim.state.time:.3f} s, {sim.frames_done} frames done")
    else:
        if out.exists() and not force:
            raise DrumflowError(f"{out}: already exists; use --force to replace it or --resume to continue it")
        sim = simulate(config, progress=progress)
        writer = TrajectoryWriter(out, sim.drum, sim.diameter, config_json=config.to_json(), force=force,
                                  with_step_mean_velocity=True)
    with writer:
        if sim.phase == "fill":
            fill = sim.settle()
            log(f"filled: {fill.count} beads, fill level {fill.fill_level:.3f} D, "
                f"packing fraction {fill.packing_fraction:.3f}, settled in {sim.settle_time:.2f} s")
            _checkpoint(writer, sim)
        sim.on_transient_checkpoint = lambda: _checkpoint(writer, sim)
        for frame in sim:
            writer.write(frame)
            if sim.frames_done % CHECKPOINT_EVERY == 0 or sim.phase == "done":
                _checkpoint(writer, sim)
        summary = sim.summary()
        _checkpoint(writer, sim, summary)
    return summary


def _checkpoint(writer, sim, summary=None) -> None:
    arrays, attrs = sim.checkpoint()
    if summary is not None:
        attrs["summary"] = json.dumps(summary)
    writer.write_checkpoint(arrays, attrs)


# -- coarse-graining ------------------------------------------------------------------------------
def _serial_map(fn, *iterables) -> list:
    return [fn(*a) for a in zip(*iterables)]


def _read(path, velocity):
    from .io import read_trajectory

    return read_trajectory(path, velocity=velocity)


def _member_density(path, d_mean, velocity, progress=False):
    from .coarse import surface_density

    return surface_density(_read(path, velocity), d_mean, progress=progress)


def _member_accumulate(path, grid, snapshot: bool, velocity, progress=False):
    from .coarse import accumulate_run

    return accumulate_run(_read(path, velocity), grid, snapshot_frame=-1 if snapshot else None,
                          progress=progress)


def _member_local_temperature(path, grid, acc, velocity, progress=False):
    from .coarse import accumulate_local_temperature

    return accumulate_local_temperature(_read(path, velocity), grid, acc, progress=progress)


def coarse_grain_files(paths: Sequence, options: AnalysisOptions = AnalysisOptions(), *,
                       map_fn: Callable | None = None, progress: bool = False):
    """Coarse-grain trajectory files into one Fields, each file a task of ``map_fn``.

    map_fn(fn, *iterables) -> list runs the per-file passes (serially by default; the
    sweep passes a dask map).  Pass 1 (free surface) and pass 2 (fields), and for the
    local temperature pass 3, run per file; their accumulators are merged exactly
    (Chan et al.), so the result does not depend on how the files are distributed.
    progress: a bar per pass and file (serial map only; a dask map shows its own).
    """
    from .coarse import fields_from_accumulators, grid_from_density, mean_diameter

    paths = [str(p) for p in paths]
    if not paths:
        raise DrumflowError("analyze: no trajectory file given")
    options = options if isinstance(options, AnalysisOptions) else AnalysisOptions(**options)
    n = len(paths)
    vel = [options.velocity] * n
    bars = [bool(progress and map_fn is None)] * n
    map_fn = map_fn or _serial_map
    # every file is opened (and checked: one drum, valid beads) before any pass starts
    d_mean = mean_diameter([_read(p, options.velocity) for p in paths])
    density = reduce(lambda a, b: a.merge(b), map_fn(_member_density, paths, [d_mean] * n, vel, bars))
    grid = grid_from_density(density, theta_deg=options.theta_deg, cell=options.cell)
    acc = reduce(lambda a, b: a.merge(b),
                 map_fn(_member_accumulate, paths, [grid] * n, [k == 0 for k in range(n)], vel, bars))
    local = None
    if options.temperature == "local":
        local = reduce(lambda a, b: a.merge(b),
                       map_fn(_member_local_temperature, paths, [grid] * n, [acc] * n, vel, bars))
    fields = fields_from_accumulators(acc, grid, threshold=options.threshold, local_temperature=local)
    return replace(fields, attrs={**fields.attrs, "velocity": options.velocity,
                                  "analysis_options": options.to_dict()})


def fields_options(path) -> dict | None:
    """The analysis options stored in a fields file (None when it has none, or cannot be read)."""
    from .io import read_fields

    try:
        fields, _ = read_fields(path)
    except DrumflowError:
        return None
    return fields.attrs.get("analysis_options")


def analyze_files(paths: Sequence, out, options: AnalysisOptions = AnalysisOptions(), *,
                  force: bool = False, map_fn: Callable | None = None, progress: bool = False,
                  closure_options=None, require_closure: bool = False, log=None):
    """Coarse-grain trajectories and run the closure analysis into one NetCDF fields file.

    The fields file is written whenever coarse-graining succeeded: a closure step that cannot
    be done is recorded in the file (attributes step_<name> and step_<name>_reason, docs/formats.md)
    and reported once through ``log`` (default: one line on standard error), and the steps that
    do not need it still run.  require_closure: after writing, raise ClosureIncomplete (exit
    status 3 of the CLI) when a step is not ok.  Returns (fields, closure_result).
    """
    from .io import write_fields
    from .io._common import prepare_output

    out = Path(out)
    prepare_output(out, force, "fields file")
    fields = coarse_grain_files(paths, options, map_fn=map_fn, progress=progress)
    result = _closure_quiet(fields, closure_options)
    write_fields(out, fields, result, force=force)
    _closure_outcome(result, out, require_closure, log)
    return fields, result


class ClosureIncomplete(DrumflowError):
    """The closure was required (``--require-closure``) and a step is not ok; the file is written."""


def _closure_quiet(fields, closure_options):
    """closure() with its ClosureWarning held back (the outcome is reported once, by _closure_outcome)."""
    import warnings

    from .closure import ClosureWarning, closure

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ClosureWarning)
        return closure(fields, closure_options)


def _closure_outcome(result, out, require_closure, log):
    line = result.problems()
    if not line:
        return
    if require_closure:
        raise ClosureIncomplete(f"{out}: written, but the closure is incomplete: {line}")
    (log or (lambda msg: print(msg, file=sys.stderr)))(f"warning: {out}: closure incomplete: {line}")


def closure_file(path, out=None, closure_options=None, *, force: bool = False, require_closure: bool = False,
                 log=None):
    """Run the closure again on an existing fields file, without its trajectories.

    out: the new file (default: ``path`` itself, which needs ``force``). The fields are copied
    unchanged (a new phase threshold recomputes the phase); the closure is replaced.
    Returns (fields, closure_result).
    """
    from dataclasses import replace as _replace

    from .closure import ClosureOptions, with_threshold
    from .io import read_fields, write_fields
    from .io._common import prepare_output

    path = Path(path)
    out = Path(out) if out is not None else path
    if out.resolve() == path.resolve() and not force:
        raise DrumflowError(f"{out}: already exists (it is the input); use --force to replace its closure, "
                            "or --out NEW.nc")
    if out.resolve() != path.resolve():
        prepare_output(out, force, "fields file")
    fields, _ = read_fields(path)
    opts = ClosureOptions.make(closure_options)
    fields = with_threshold(fields, opts.threshold)
    if opts.threshold is not None:
        opts = _replace(opts, threshold=None)  # applied; the file records the fields' own threshold
    result = _closure_quiet(fields, opts)
    write_fields(out, fields, result, force=True)
    _closure_outcome(result, out, require_closure, log)
    return fields, result


# -- report ------------------------------------------------------------------------------------------
def report_files(paths: Sequence, out_dir, *, force: bool = False, progress: bool = False) -> dict:
    """Figures, summary.json and report.html for one or more fields files.

    A file whose closure is partly done is reported with what was done (the report says which
    steps were skipped and why); a file with no closure at all is refused.
    """
    from .io import read_fields
    from .plots import report

    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()) and not force:
        raise DrumflowError(f"{out_dir}: already exists and is not empty; use --force to replace its contents")
    items = []
    for p in paths:
        fields, result = read_fields(p)
        if result is None:
            raise DrumflowError(f"{p}: holds no closure results (F, G, K); run 'drumflow closure {p} --force' "
                                "to add them")
        items.append((fields, result))
    items.sort(key=lambda fr: fr[0].omega_rpm)
    out_dir.mkdir(parents=True, exist_ok=True)
    return report(items, out_dir, progress=progress)
