"""Sweeps: rotation speeds x independent packings, serially or on a dask cluster.

Layout of a sweep directory::

    DIR/rpm6/run00.h5 ...        one trajectory per member (resumable)
    DIR/fields_rpm6.nc           coarse-grained fields + closure per speed
    DIR/report/                  figures, summary.json, report.html
    DIR/sweep.json               what was run, with each member's summary

A finished member is never recomputed or overwritten (``force`` restarts
everything); an interrupted one resumes from its checkpoint.  A speed's
fields file is kept when none of its members changed and it was made with the
same analysis options, and recomputed from them otherwise; the report is
always redrawn from the fields files.  The wiring of each member (simulate to a
file, coarse-grain, closure) is :mod:`drumflow.pipeline`, shared with the CLI.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .. import pipeline
from ..pipeline import AnalysisOptions
from ..types import DrumflowError

__all__ = ["Member", "plan_sweep", "run_sweep"]


@dataclass(frozen=True)
class Member:
    """One simulation of a sweep: speed (rpm), packing index, seed, output path."""

    rpm: float
    index: int
    seed: int
    path: Path


def _rpm_tag(rpm: float) -> str:
    return f"rpm{rpm:g}".replace("-", "m").replace(".", "p")


def plan_sweep(speeds: Sequence[float], runs: int, out: Path, base_seed: int = 0) -> list[Member]:
    """The members of a sweep; packing k of every speed uses seed base_seed + k."""
    if runs < 1:
        raise DrumflowError(f"sweep: runs = {runs} is out of range: allowed [1, inf)")
    if not speeds:
        raise DrumflowError("sweep: no speed given")
    out = Path(out)
    return [Member(float(rpm), k, base_seed + k, out / _rpm_tag(rpm) / f"run{k:02d}.h5")
            for rpm in speeds for k in range(runs)]


def _run_member(config, member: Member, force: bool, progress: bool) -> dict:
    from ..sim import with_overrides

    cfg = with_overrides(config, **{"drum.rpm": member.rpm, "seed": member.seed})
    member.path.parent.mkdir(parents=True, exist_ok=True)
    if not force and pipeline.run_is_complete(member.path):
        return {"path": str(member.path), "status": "complete (kept)"}
    resume = member.path.exists() and not force
    try:
        summary = pipeline.simulate_to_file(cfg, member.path, force=force, resume=resume, progress=progress,
                                         log=lambda m: None if not progress else print(m, file=sys.stderr))
    except DrumflowError:
        if not resume:
            raise
        # a file without a usable checkpoint (killed before settling ended): start it again
        summary = pipeline.simulate_to_file(cfg, member.path, force=True, progress=progress)
    return {"path": str(member.path), "status": "simulated", "summary": summary}


class _Executor:
    """map() in order, serially or on a dask.distributed client."""

    def __init__(self, workers: int | None, scheduler: str | None, progress: bool):
        self.progress = progress
        self.client = self.cluster = None
        if workers is None and scheduler is None:
            return
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - optional dependency
            raise DrumflowError("sweep: --workers/--scheduler need dask.distributed "
                                "(pip install 'drumflow[sweep]')") from None
        if scheduler is None:
            if workers < 1:
                raise DrumflowError(f"sweep: workers = {workers} is out of range: allowed [1, inf)")
            self.cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler)

    def map(self, fn, *iterables, desc: str | None = None) -> list:
        from tqdm.auto import tqdm

        args = list(zip(*iterables))
        show = self.progress and desc is not None and len(args) > 1
        if self.client is None:
            return [fn(*a) for a in tqdm(args, desc=desc, unit="task", disable=not show)]
        from dask.distributed import as_completed

        futures = self.client.map(fn, *map(list, zip(*args)), pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        out: list = [None] * len(futures)
        with tqdm(total=len(futures), desc=desc, unit="task", disable=not show) as bar:
            for fut in as_completed(futures):
                out[index[fut.key]] = fut.result()
                bar.update(1)
        return out

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def run_sweep(config, speeds: Sequence[float], runs: int, out, *, workers: int | None = None,
              scheduler: str | None = None, force: bool = False, analyze: bool = True,
              report: bool = True, progress: bool = True,
              analysis: AnalysisOptions = AnalysisOptions()) -> dict:
    """Simulate and coarse-grain every member (on dask when asked), analyse per speed, report.

    analysis: the coarse-graining options, as for ``drumflow analyze`` (the fields of a
    speed equal those of ``analyze`` on its members' files).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    members = plan_sweep(speeds, runs, out, base_seed=config.seed)
    ex = _Executor(workers, scheduler, progress)
    try:
        serial_progress = progress and ex.client is None and len(members) == 1
        results = ex.map(_run_member, [config] * len(members), members, [force] * len(members),
                         [serial_progress] * len(members), desc="simulate")
        manifest = {"config": json.loads(config.to_json()), "speeds": list(map(float, speeds)),
                    "runs": runs, "analysis": analysis.to_dict(), "members": results}
        fields_files = []
        if analyze:
            for rpm in speeds:
                idx = [k for k, m in enumerate(members) if m.rpm == float(rpm)]
                nc = out / f"fields_{_rpm_tag(rpm)}.nc"
                fresh = any(results[k]["status"] == "simulated" for k in idx)
                same_options = nc.exists() and pipeline.fields_options(nc) == analysis.to_dict()
                if same_options and not fresh and not force:
                    fields_files.append(str(nc))  # up to date with its members: kept
                    continue
                # replaced only when its members changed (or with force): derived from them
                pipeline.analyze_files([members[k].path for k in idx], nc, analysis, force=True,
                                       map_fn=ex.map)
                fields_files.append(str(nc))
            manifest["fields"] = fields_files
    finally:
        ex.close()
    if report and fields_files:
        written = pipeline.report_files(fields_files, out / "report", force=True, progress=progress)
        manifest["report"] = str(out / "report")
        manifest["report_files"] = len(written["files"])
    (out / "sweep.json").write_text(json.dumps(manifest, indent=1, default=str))
    return manifest
