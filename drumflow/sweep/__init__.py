"""Sweeps: rotation speeds x independent packings, serially or on a dask cluster.

Layout of a sweep directory::

    DIR/rpm6/run00.h5 ...        one trajectory per member (resumable)
    DIR/fields_rpm6.nc           coarse-grained fields + closure per speed
    DIR/report/                  figures, summary.json, report.html
    DIR/sweep.json               what was run, with each member's summary

A finished member is never recomputed or overwritten (``force`` restarts
everything); an interrupted one resumes from its checkpoint.  A member made with
another configuration (its ``config_hash``, docs/formats.md), or with none recorded,
is refused before anything runs, naming the keys that differ (``force`` recomputes
it).  A speed's fields file is kept when none of its members changed and its
``config_hash`` (analysis and closure options, members' hashes) is the one this
sweep would write, and recomputed from them otherwise; the report is always
redrawn from the fields files.  Every file is finished atomically (docs/formats.md).  The wiring of each member (simulate to a
file, coarse-grain, closure) is :mod:`drumflow.pipeline`, shared with the CLI.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .. import pipeline
from .._atomic import write_text_atomic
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


def _member_config(config, member: Member):
    from ..sim import with_overrides

    return with_overrides(config, **{"drum.rpm": member.rpm, "seed": member.seed})


_REFUSAL = "use --force to recompute the members, or another --out"


def _check_members(config, members: Sequence[Member], force: bool, log) -> list[bool]:
    """Before anything runs: per member, whether it is (re)started from scratch.

    A member file made with another configuration, or without a recorded one, is refused
    (one line naming the differing keys), unless ``force``; an unreadable one (killed while
    its file was being created) is started again.
    """
    if force:
        return [True] * len(members)
    restart, refused = [], []
    for m in members:
        if not m.path.exists():
            restart.append(False)
            continue
        try:
            pipeline.check_run_config(m.path, _member_config(config, m), _REFUSAL)
        except DrumflowError as exc:
            if getattr(exc, "reason", None) == "corrupt":
                log(f"{m.path}: {exc}; simulating it again")
                restart.append(True)
                continue
            if getattr(exc, "reason", None) == "locked":
                raise DrumflowError(f"sweep: {exc} (another sweep into this directory?)") from None
            refused.append(str(exc))
            restart.append(False)
            continue
        restart.append(False)
    if refused:
        more = f" [{len(refused)} of {len(members)} members refused]" if len(refused) > 1 else ""
        raise DrumflowError(f"sweep: {refused[0]}{more}")
    return restart


def _run_member(config, member: Member, force: bool, progress: bool) -> dict:
    cfg = _member_config(config, member)
    digest = pipeline.sim_config_hash(cfg)
    member.path.parent.mkdir(parents=True, exist_ok=True)
    if not force and pipeline.run_is_complete(member.path):
        pipeline.check_run_config(member.path, cfg, _REFUSAL)  # checked before the sweep started; again here
        return {"path": str(member.path), "status": "complete (kept)", "config_hash": digest}
    resume = member.path.exists() and not force
    summary = pipeline.simulate_to_file(cfg, member.path, force=force, resume=resume, progress=progress,
                                        log=lambda m: None if not progress else print(m, file=sys.stderr))
    return {"path": str(member.path), "status": "simulated", "summary": summary, "config_hash": digest}


CONNECT_TIMEOUT_S = 10.0  # --scheduler: seconds to reach the scheduler before giving up


class _Executor:
    """map() in order, serially or on a dask.distributed client.

    A worker that dies while running a task (killed, out of memory) has the task run again
    on another worker by the scheduler; a member's file then resumes from its checkpoint.
    """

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
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError) as exc:
                raise DrumflowError(f"sweep: --scheduler {scheduler}: cannot connect within {CONNECT_TIMEOUT_S:g} s "
                                    f"({' '.join(str(exc).split())[:160]}); start the scheduler first or check "
                                    "the address (tcp://HOST:PORT)") from None

    def map(self, fn, *iterables, desc: str | None = None) -> list:
        from tqdm.auto import tqdm

        args = list(zip(*iterables))
        show = self.progress and desc is not None and len(args) > 1
        if self.client is None:
            return [fn(*a) for a in tqdm(args, desc=desc, unit="task", disable=not show)]
        from dask.distributed import as_completed
        from distributed import KilledWorker

        futures = self.client.map(fn, *map(list, zip(*args)), pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        out: list = [None] * len(futures)
        with tqdm(total=len(futures), desc=desc, unit="task", disable=not show) as bar:
            for fut in as_completed(futures):
                try:
                    out[index[fut.key]] = fut.result()
                except KilledWorker as exc:
                    raise DrumflowError(f"sweep: task {fut.key} killed every worker that ran it ({exc}); "
                                        "its files are kept: rerun the same command to continue") from None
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
    restart = _check_members(config, members, force, lambda m: print(m, file=sys.stderr) if progress else None)
    ex = _Executor(workers, scheduler, progress)
    try:
        serial_progress = progress and ex.client is None and len(members) == 1
        results = ex.map(_run_member, [config] * len(members), members, restart,
                         [serial_progress] * len(members), desc="simulate")
        manifest = {"config": json.loads(config.to_json()), "config_hash": pipeline.sim_config_hash(config),
                    "speeds": list(map(float, speeds)), "runs": runs, "analysis": analysis.to_dict(),
                    "members": results}
        fields_files = []
        if analyze:
            for rpm in speeds:
                idx = [k for k, m in enumerate(members) if m.rpm == float(rpm)]
                nc = out / f"fields_{_rpm_tag(rpm)}.nc"
                fresh = any(results[k]["status"] == "simulated" for k in idx)
                expected = pipeline.fields_config_hash(analysis.to_dict(), pipeline._closure_dict(None),
                                                       [results[k]["config_hash"] for k in idx])
                current = nc.exists() and pipeline.stored_fields_hash(nc) == expected
                if current and not fresh and not force:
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
    write_text_atomic(out / "sweep.json", json.dumps(manifest, indent=1, default=str))
    return manifest
