"""The pipeline's wiring: simulate to a file, coarse-grain files, run the closure, report.

The stages (``sim``, ``coarse``, ``closure``, ``plots``) never import each other;
this module and ``drumflow.io`` join them.  The CLI verbs and the sweep (serial or
on dask workers) call the same functions here, so that ``drumflow analyze`` and a
sweep give the same fields from the same trajectories.

Each function takes paths and small frozen options and returns a plain result.
Existing outputs are never overwritten unless ``force``; an interrupted simulation
resumes from the checkpoint kept in its own trajectory file.

Four sections: simulation (:func:`simulate_to_file`, resumable), coarse-graining
(:func:`coarse_grain_files`), closure (:func:`analyze_files`, :func:`closure_file`) and report
(:func:`report_files`, :func:`report`); the configuration hashes are drumflow._config_hash's.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from pathlib import Path

from . import _faults
from ._config_hash import (  # noqa: F401  (re-exported: part of the pipeline's API)
    RESULT_NEUTRAL_KEYS,
    config_differences,
    fields_config_hash,
    flat_config,
    result_config as _result_config,
    sim_config_hash,
)
from .types import (  # noqa: F401  (AnalysisOptions, VELOCITIES re-exported: part of the pipeline's API)
    VELOCITIES,
    AnalysisOptions,
    DrumflowError,
    Provenance,
    RunIdentity,
)

__all__ = ["AnalysisOptions", "simulate_to_file", "run_identity", "run_is_complete", "coarse_grain_files",
           "fields_options", "analyze_files", "report_files", "closure_file", "ClosureIncomplete",
           "sim_config_hash", "config_differences", "check_run_config", "fields_config_hash",
           "stored_fields_hash", "RESULT_NEUTRAL_KEYS", "flat_config", "report", "early_recording",
           "steady_state_record"]

CHECKPOINT_EVERY = 10  # frames between checkpoints (and after settling, and at the end)
def check_run_config(path, config, what: str = "use --force to start it again with this configuration") -> None:
    """Refuse (one line) a trajectory file that was not made with ``config``.

    A file without a ``config_hash`` (written before drumflow stored one) is unknown and refused too.
    """
    from .io import read_run_config

    stored_json, stored_hash = read_run_config(path)
    if stored_hash is None:
        raise DrumflowError(f"{path}: has no config_hash (written before drumflow recorded one, or not by "
                            f"drumflow simulate): cannot tell whether it was made with this configuration; {what}")
    if stored_hash != sim_config_hash(config):
        diff = config_differences(stored_json or "{}", config) or "the stored configuration does not match its hash"
        raise DrumflowError(f"{path}: was made with another configuration ({diff}); {what}")


def _stored_provenance(path) -> Provenance:
    """The Provenance of a fields file (empty when it cannot be read)."""
    from .io import read_fields

    try:
        fields, _ = read_fields(path)
    except DrumflowError:
        return Provenance()
    return Provenance.of(fields)


def stored_fields_hash(path) -> str | None:
    """The ``config_hash`` of a fields file (None when it has none or cannot be read)."""
    return _stored_provenance(path).config_hash


def _member_configs(paths) -> tuple[list, dict]:
    """The members' config hashes, and the configuration keys they all share (flat, dotted;
    without solver.threads; empty when a member holds none, e.g. an imported trajectory)."""
    from .io import read_run_config

    hashes, common = [], None
    for p in paths:
        stored, digest = read_run_config(p)
        hashes.append(digest)
        if common == {}:
            continue
        flat = _result_config(stored) if stored else {}
        common = flat if common is None else {k: v for k, v in common.items() if k in flat and flat[k] == v}
    return hashes, common or {}


def _closure_dict(closure_options) -> dict:
    from .closure import ClosureOptions

    return ClosureOptions.make(closure_options).to_dict()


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
    """Run the drum protocol for ``config`` into the H5MD file ``out``, as ``drumflow simulate`` does.

    The public way to write a run: the file holds the configuration, its hash, the steady state,
    the step-mean velocity and checkpoints (:func:`run_identity`), so that it can be resumed,
    joined to a sweep and analysed with ``velocity="step_mean"``.

    Parameters
    ----------
    config : SimConfig
        The run's configuration (:func:`drumflow.load_config`, :func:`drumflow.sim.preset`).
    out : str or Path
        The trajectory file to write.
    force : bool
        Replace an existing ``out``. The new run is written under a temporary name beside it and
        takes its place once it holds its first checkpoint (after settling): until then a kill
        leaves the old file as it was.
    resume : bool
        Continue an interrupted run from the checkpoint in ``out``; the file must have been made
        with ``config`` (its ``config_hash``; solver.threads may differ), else it is refused naming
        the differing keys (with ``force`` too: started again). A finished run is left untouched;
        a run killed before its first checkpoint (while settling) starts again.
    progress : bool
        Show a progress bar.
    log : callable or None
        Where the one-line notes go (default: standard error).

    Returns
    -------
    dict
        The run summary (fill, NLGS statistics, overlaps, timing).

    Raises
    ------
    DrumflowError
        One line: an existing ``out`` without ``force`` or ``resume``, a file made with another
        configuration, or a run stopped by the solver's divergence guard (the frames written so
        far are kept).
    """
    out = Path(out)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    stored = None
    if resume and out.exists():
        stored, force = _resume_point(out, config, force, log)
    if stored is not None:
        ck, n_frames = stored
        if ck.phase == "done":
            log(f"{out}: run already complete, nothing to do")
            return dict(ck.summary or {})
        sim, writer = _resumed_run(out, ck, n_frames, config, progress, log)
    else:
        if out.exists() and not force:
            raise DrumflowError(f"{out}: already exists; use --force to replace it or --resume to continue it")
        sim, writer = _new_run(out, config, force, progress)
    return _run_into(sim, writer, out, log)


def _resume_point(out: Path, config, force: bool, log):
    """((RunCheckpoint, frames at the checkpoint) or None, force) for ``--resume`` of ``out``."""
    from .io import read_checkpoint
    from .sim import RunCheckpoint

    try:
        check_run_config(out, config, "use --force to start it again with this configuration, or resume it "
                                      "with the options it was started with")
    except DrumflowError:
        if not force:
            raise
        log(f"{out}: not made with this configuration: --force starts it again")
        return None, force
    stored = read_checkpoint(out)
    if stored is None:
        log(f"{out}: no checkpoint yet (stopped while settling): starting the run again")
        return None, True
    return (RunCheckpoint.from_store(stored.arrays, stored.attrs), stored.n_frames), force


def _resumed_run(out: Path, ck, n_frames: int, config, progress: bool, log):
    """The simulation and writer that continue ``out`` from its checkpoint ``ck``."""
    from .io import TrajectoryWriter
    from .sim import Simulation

    # the stored config passed check_run_config; only solver.threads may differ (RESULT_NEUTRAL_KEYS)
    sim = Simulation.from_checkpoint(ck, threads=config.solver.threads, progress=progress)
    writer = TrajectoryWriter(out, sim.drum, sim.diameter, append=True)
    if writer.n_frames > n_frames:
        writer.truncate(n_frames)
    log(f"{out}: resuming at t = {sim.state.time:.3f} s, {sim.frames_done} frames done")
    return sim, writer


def _new_run(out: Path, config, force: bool, progress: bool):
    """A fresh simulation and its writer; with ``force`` on an existing ``out``, a temporary file."""
    from .io import TrajectoryWriter
    from .io._common import temp_sibling
    from .sim import simulate

    sim = simulate(config, progress=progress)
    target = temp_sibling(out) if out.exists() else out  # --force: the old file stays until replaced
    writer = TrajectoryWriter(target, sim.drum, sim.diameter, run_identity(config, label=out),
                              force=force or target != out, with_step_mean_velocity=True,
                              with_contact_stress=True, geometry=sim.geometry)
    return sim, writer


def run_identity(config, label=None) -> RunIdentity:
    """What a trajectory of ``config`` records of its run: the configuration JSON, its hash (which
    resume and sweep compare) and the steady state measured at its speed; ``label`` names the file
    in errors."""
    config_json = config.to_json()
    return RunIdentity(config_json=config_json, config_hash=sim_config_hash(config), label=label,
                       steady_state=steady_state_record(flat_config(json.loads(config_json))))


def _run_into(sim, writer, out: Path, log) -> dict:
    """Iterate ``sim`` to the end of the protocol, writing frames and checkpoints; the summary."""
    diverged = _diverged_errors()
    try:
        with writer:
            if sim.phase == "fill":
                fill = _settle(sim)
                log(f"filled: {fill.count} beads, fill level {fill.fill_level:.3f} D, "
                    f"packing fraction {fill.packing_fraction:.3f}, settled in {sim.settle_time:.2f} s")
                _checkpoint(writer, sim)
            if writer.path != out:
                _faults.hit("replace")
                writer.move_to(out)  # the new run holds its first checkpoint: it replaces the old file
            sim.on_transient_checkpoint = lambda: _checkpoint(writer, sim)
            for frame in sim:
                writer.write(frame)
                _faults.hit("frame")
                if sim.frames_done % CHECKPOINT_EVERY == 0 or sim.phase == "done":
                    _checkpoint(writer, sim)
            summary = sim.summary()
            _checkpoint(writer, sim, summary)
    except diverged as exc:
        kept = (f"the {writer.n_frames} frames written so far are kept in it" if writer.path == out
                else "the previous file is kept")
        _drop_temporary(writer, out)
        what = " ".join(str(exc).split())
        what = what if "diverged" in what else f"the simulation diverged: {what}"
        raise DrumflowError(f"{out}: {what}; {kept}") from None
    except BaseException:
        _drop_temporary(writer, out)
        raise
    return summary


def _drop_temporary(writer, out: Path) -> None:
    """Remove a --force run's temporary file that never replaced ``out`` (it holds no checkpoint)."""
    if Path(writer.path) != out:
        writer.close()
        try:
            Path(writer.path).unlink()
        except OSError:
            pass


def _diverged_errors() -> tuple:
    """The solver's divergence error (drumflow.sim.SimulationDiverged), when this version has it."""
    from . import sim

    err = getattr(sim, "SimulationDiverged", None)
    return (err,) if isinstance(err, type) and issubclass(err, BaseException) else ()


def _settle(sim):
    """sim.settle(); with the 'settle' fault armed, a kill point after each chunk of solver steps."""
    if not _faults.armed("settle"):
        return sim.settle()
    solver = sim.solver
    advance = solver.advance

    def advance_then_hit(n, *args, **kwargs):
        result = advance(n, *args, **kwargs)
        _faults.hit("settle")
        return result

    solver.advance = advance_then_hit
    try:
        return sim.settle()
    finally:
        del solver.advance


def _checkpoint(writer, sim, summary=None) -> None:
    ck = sim.checkpoint()
    writer.write_checkpoint(*(ck if summary is None else ck.with_summary(summary)).to_store())


# -- coarse-graining ------------------------------------------------------------------------------
def _read(path, velocity):
    from .io import read_trajectory

    return read_trajectory(path, velocity=velocity)


def coarse_grain_files(paths: Sequence, options: AnalysisOptions = AnalysisOptions(), *,
                       map_fn: Callable | None = None, progress: bool = False):
    """Coarse-grain trajectory files into one Fields, each file a task of ``map_fn``.

    map_fn(fn, *iterables) -> list runs the per-file passes (serially by default; the
    sweep passes a dask map).  Pass 1 (free surface) and pass 2 (fields), and for the
    local temperature pass 3, run per file; their accumulators are merged exactly
    (Chan et al.), so the result does not depend on how the files are distributed.
    progress: a bar per pass and file (serial map only; a dask map shows its own).
    """
    return _coarse_grain(paths, options, map_fn=map_fn, progress=progress).fields


def _coarse_grain(paths: Sequence, options: AnalysisOptions, *, map_fn: Callable | None = None,
                  progress: bool = False):
    """drumflow.coarse.CoarseGrained of the files: the fields, and those without each time block of one
    file or each of several files (docs/method.md, "Error bars"), with the options recorded."""
    from .coarse import coarse_grain_runs

    paths = [str(p) for p in paths]
    if not paths:
        raise DrumflowError("analyze: no trajectory file given")
    options = AnalysisOptions.make(options)
    done = coarse_grain_runs(paths, open_run=partial(_read, velocity=options.velocity),
                             theta_deg=options.theta_deg, threshold=options.threshold, cell=options.cell,
                             temperature=options.temperature, time_blocks=options.time_blocks,
                             map_fn=map_fn, merge=_merge, progress=progress)
    fields = replace(Provenance.of(done.fields), velocity=options.velocity,
                     analysis_options=options.to_dict()).applied_to(done.fields)
    if fields.attrs.get("geometry_kind", "drum") != "drum":  # a silo or incline: z = 0 on its free surface
        from .closure.surface import surface_frame

        fields = surface_frame(fields)
        shift = fields.attrs["surface_shift_d"]
        done = replace(done, leave_one_out=tuple(surface_frame(f, shift) for f in done.leave_one_out))
    return replace(done, fields=fields)


def _merge(a, b):
    """One exact merge of two members' accumulators (a kill point of the reliability tests)."""
    merged = a.merge(b)
    _faults.hit("merge")
    return merged


def _with_config_hash(fields, closure_options, member_hashes):
    """``fields`` with its provenance's config_hash and member_config_hashes (docs/formats.md)."""
    prov = Provenance.of(fields)
    digest = None  # a fields file from before the analysis options were recorded: its origin is unknown
    if prov.analysis_options is not None:
        digest = fields_config_hash(prov.analysis_options, _closure_dict(closure_options), member_hashes)
    return replace(prov, member_config_hashes=tuple(member_hashes), config_hash=digest).applied_to(fields)


def fields_options(path) -> dict | None:
    """The analysis options stored in a fields file (None when it has none, or cannot be read)."""
    return _stored_provenance(path).analysis_options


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
    done = _coarse_grain(paths, options, map_fn=map_fn, progress=progress)
    fields = done.fields
    hashes, common = _member_configs(paths)
    if common:  # what the fields were made from: a study report groups fields files by it
        fields = replace(Provenance.of(fields), sim_config=common).applied_to(fields)
    fields = _with_config_hash(fields, closure_options, hashes)
    result = _closure_quiet(fields, closure_options)
    from .stats import steady_state, subset_spread

    if done.leave_one_out:
        result = replace(result, spread=subset_spread(done.leave_one_out, closure_options, kind=done.subsets,
                                                     whole_frames=fields.n_frames))
    result = replace(result, steady=steady_state(fields), rheology=_rheology(fields, result, done.leave_one_out))
    write_fields(fields, out, result, force=force)
    _warn_early_recording(common, log)
    _warn_unsteady(result.steady, paths, log)
    _closure_outcome(result, out, require_closure, log)
    return fields, result


def steady_state_record(config: dict) -> dict | None:
    """What a trajectory records of its steady state (docs/formats.md, section 3): after how many turns
    its frames start, and the end of the spin-up measured at the nearest measured speed
    (drumflow/data/transient.json); None when nothing is measured."""
    from .io.reference import read_transient

    measured = read_transient()
    turns, rpm = config.get("protocol.transient_turns"), config.get("drum.rpm")
    if not measured or turns is None or rpm is None:
        return None
    nearest = min(measured, key=lambda s: abs(s - abs(float(rpm))))
    return {"recording_starts_after_turns": float(turns), "measured_transient_turns": float(measured[nearest]),
            "measured_at_rpm": float(nearest), "steady": bool(float(turns) >= measured[nearest]),
            "source": "drumflow/data/transient.json (studies/transient_study.py, MSER-5; "
                      "docs/results.md 'Steady state')"}


def early_recording(config: dict) -> str:
    """'' or why the recorded frames of a run with this (flat) configuration start before its flow is
    steady: fewer transient turns than the spin-up measured at the nearest measured speed
    (drumflow/data/transient.json; docs/results.md, "Steady state")."""
    rec = steady_state_record(config)
    if rec is None or rec["steady"]:
        return ""
    return (f"recording starts after {rec['recording_starts_after_turns']:g} transient turns, before the end of the "
            f"spin-up measured at {rec['measured_at_rpm']:g} rpm ({rec['measured_transient_turns']:.2f} turns; "
            "docs/results.md, 'Steady state'): the first frames are not steady flow")


def _warn_early_recording(config: dict, log) -> None:
    why = early_recording(config)
    if why:
        (log or (lambda msg: print(msg, file=sys.stderr)))(f"warning: {why}")


def _warn_unsteady(steady, paths, log) -> None:
    """One warning per run whose recorded frames fail the stationarity test (docs/method.md, "Steady state")."""
    if steady is None:
        return
    for k in steady.unsteady_runs():
        where = paths[k] if k < len(paths) else f"run {k}"
        (log or (lambda msg: print(msg, file=sys.stderr)))(
            f"warning: {where}: the recorded frames start before the flow is steady ({steady.why(k)}); "
            "record after a longer transient (--rotations) or drop the first frames (drumflow import --first-step)")


class ClosureIncomplete(DrumflowError):
    """The closure was required (``--require-closure``) and a step is not ok; the file is written."""


def _rheology(fields, result, subsets=()):
    """The rheology of fields with stress (drumflow.closure.rheology), None for fields without:
    their attrs["stress"] already says why."""
    if fields.stress is None:
        return None
    from .closure import measure_rheology

    return measure_rheology(fields, result, subsets)


# the rheology's numbers that need the subsets (the trajectories), which closure_file cannot remake
_RHEOLOGY_FROM_SUBSETS = ("mu_s_err", "mu_2_err", "I_0_err", "mu_1_err", "b_err", "nu_max_err", "a_nu_err", "A_err",
                          "creep_fraction", "creep_fraction_err", "creep_cells", "creep", "subsets")


def _closure_quiet(fields, closure_options):
    """fit_closure() with its ClosureWarning held back (the outcome is reported once, by _closure_outcome)."""
    import warnings

    from .closure import ClosureWarning, fit_closure

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ClosureWarning)
        return fit_closure(fields, closure_options)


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
    # the input first (a missing file, a trajectory, a damaged file), then the options, then the output:
    # an error names the real problem, not what writing would have done
    fields, old = read_fields(path)
    opts = ClosureOptions.make(closure_options)
    if out.resolve() == path.resolve() and not force:
        raise DrumflowError(f"{out}: already exists (it is the input); use --force to replace its closure, "
                            "or --out NEW.nc")
    if out.resolve() != path.resolve():
        prepare_output(out, force, "fields file")
    prov = Provenance.of(fields)
    if prov.member_config_hashes is not None:
        fields = _with_config_hash(fields, opts, prov.member_config_hashes)
    else:  # written before drumflow recorded the members' hashes: the new closure's origin is unknown too
        fields = replace(prov, config_hash=None).applied_to(fields)
    moved_threshold = opts.threshold is not None and float(opts.threshold) != float(fields.threshold)
    fields = with_threshold(fields, opts.threshold)
    if opts.threshold is not None:
        opts = _replace(opts, threshold=None)  # applied; the file records the fields' own threshold
    from .stats import steady_state

    result = replace(_closure_quiet(fields, opts), steady=steady_state(fields))  # from the file's own series
    spread = getattr(old, "spread", None)
    if spread is not None:
        # the subsets' closure cannot be rerun without the trajectories: their error bars stay only
        # when they were made with the same closure options
        if not moved_threshold and _spread_options(old.options) == _spread_options(opts.to_dict()):
            result = replace(result, spread=spread)
        else:
            (log or (lambda msg: print(msg, file=sys.stderr)))(
                f"note: {out}: the time-block (or packing) error bars are dropped: they were made with other "
                "closure options; run drumflow analyze on the trajectories to remake them")
    rheology = _rheology(fields, result)
    if rheology is not None and getattr(old, "rheology", None) is not None and not moved_threshold:
        # its errors and creep map depend on the fields' subsets only, not on the closure options
        rheology = replace(rheology, **{k: getattr(old.rheology, k) for k in _RHEOLOGY_FROM_SUBSETS})
    result = replace(result, rheology=rheology)
    write_fields(fields, out, result, force=True)
    _closure_outcome(result, out, require_closure, log)
    return fields, result


def _spread_options(options) -> dict:
    """The closure options the subsets' numbers depend on (not the 2D check's: the subsets skip it)."""
    return {k: v for k, v in dict(options).items() if k not in ("solve_2d", "representations", "tol", "max_iter")}


# -- report ------------------------------------------------------------------------------------------
def report_files(paths: Sequence, out_dir, *, force: bool = False, progress: bool = False,
                 formats: Sequence[str] = ("png", "pdf")) -> dict:
    """Figures (in ``formats``), summary.json and report.html for one or more fields files.

    A file whose closure is partly done is reported with what was done (the report says which
    steps were skipped and why); a file with no closure at all is refused.
    """
    from .io import read_fields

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
    out_dir.mkdir(parents=True, exist_ok=True)
    return report(items, out_dir, progress=progress, formats=tuple(formats))


def report(items: Sequence, out_dir, **options) -> dict:
    """The report of (Fields, ClosureResult) pairs, the study they make and every quantity's error bar.

    The figures, tables, summary.json and report.html are drumflow.plots.draw_report's; the study and the
    error bars are drumflow.stats.trends' (docs/method.md, "Parameter studies"), with the reference
    ensemble's seed spread and time-block factors (drumflow.io.reference).

    Parameters
    ----------
    items : sequence of (Fields, ClosureResult)
        The pairs, one per rotation speed or study point.
    out_dir : str or Path
        Output directory (created if missing; files in it are replaced).
    **options
        Passed on to drumflow.plots.draw_report (``formats``, ``progress``, ``scatter_study``,
        ``scatter_floor``); ``scatter_floor`` defaults to the one drumflow ships.

    Returns
    -------
    dict
        ``{"figures": {name: {fmt: path}}, "summary": path, "html": path, "files": [paths]}``.

    Raises
    ------
    DrumflowError
        When an item is not a (Fields, ClosureResult) pair, there is none, or an option is bad
        (drumflow.plots.draw_report refuses them, naming the item).
    """
    from .io.reference import read_block_factors, read_scatter_floor, read_seed_spread
    from .plots import draw_report as draw
    from .stats.trends import analyse_study, uncertainty
    from .types import ClosureResult, Fields

    items = list(items)
    if not all(isinstance(it, (tuple, list)) and len(it) == 2 and isinstance(it[0], Fields)
               and isinstance(it[1], ClosureResult) for it in items):
        return draw(items, out_dir, **options)  # refused there, naming the item
    spread, factors = read_seed_spread(), read_block_factors()
    study = analyse_study(items, spread, factors) if items else None
    errors = [uncertainty(f, r, spread, factors) for f, r in items]
    options.setdefault("scatter_floor", read_scatter_floor())
    return draw(items, out_dir, study=study, uncertainties=errors, **options)
