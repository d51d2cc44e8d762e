"""The pipeline's unit tasks, wiring the stages to the files of ``drumflow.io``.

These are what the CLI verbs and the dask sweep run: each takes paths and
plain options, and returns a small JSON-able summary.  Existing outputs are
never overwritten unless ``force``; an interrupted simulation resumes from
the checkpoint kept in its own trajectory file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Sequence

from ..types import DrumflowError

__all__ = ["simulate_to_file", "analyze_files", "report_files", "run_is_complete"]

CHECKPOINT_EVERY = 10  # frames between checkpoints (and after settling, and at the end)


def run_is_complete(path: Path) -> bool:
    """True when ``path`` holds a finished simulation (its checkpoint says so)."""
    from ..io import read_checkpoint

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
    from ..io import TrajectoryWriter, read_checkpoint
    from ..sim import Simulation, simulate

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
        writer = TrajectoryWriter(out, sim.drum, sim.diameter, config_json=config.to_json(), force=force)
    with writer:
        if sim.phase == "fill":
            fill = sim.settle()
            log(f"filled: {fill.count} beads, fill level {fill.fill_level:.3f} D, "
                f"packing fraction {fill.packing_fraction:.3f}, settled in {sim.settle_time:.2f} s")
            _checkpoint(writer, sim)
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


def analyze_files(paths: Sequence, out, *, theta_deg=None, threshold: float = 0.2, cell: float = 1.0,
                  temperature: str = "paper", force: bool = False, progress: bool = False,
                  closure_options: dict | None = None):
    """Coarse-grain trajectories and run the closure analysis into one NetCDF fields file.

    Returns (fields, closure_result); the closure is None (and a warning is
    logged) only when the fields do not allow it, e.g. too few cells.
    """
    from ..closure import closure
    from ..coarse import coarse_grain
    from ..io import read_trajectory, write_fields
    from ..io._common import prepare_output

    out = Path(out)
    prepare_output(out, force, "fields file")
    if not paths:
        raise DrumflowError("analyze: no trajectory file given")
    runs = [read_trajectory(p) for p in paths]
    fields = coarse_grain(runs, theta_deg=theta_deg, threshold=threshold, cell=cell,
                          temperature=temperature, progress=progress)
    result = closure(fields, **(closure_options or {}))
    write_fields(out, fields, result, force=force)
    return fields, result


def report_files(paths: Sequence, out_dir, *, force: bool = False, progress: bool = False) -> dict:
    """Figures, summary.json and report.html for one or more fields files."""
    from ..io import read_fields
    from ..plots import report

    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()) and not force:
        raise DrumflowError(f"{out_dir}: already exists and is not empty; use --force to replace its contents")
    items = []
    for p in paths:
        fields, result = read_fields(p)
        if result is None:
            raise DrumflowError(f"{p}: holds no closure results (F, G, K); run 'drumflow analyze' on it again")
        items.append((fields, result))
    items.sort(key=lambda fr: fr[0].omega_rpm)
    out_dir.mkdir(parents=True, exist_ok=True)
    return report(items, out_dir, progress=progress)

