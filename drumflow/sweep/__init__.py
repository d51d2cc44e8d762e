"""Sweeps: rotation speeds x independent packings, serially or on a dask cluster.

Layout of a sweep directory::

    DIR/rpm6/run00.h5 ...        one trajectory per member (resumable)
    DIR/fields_rpm6.nc           coarse-grained fields + closure per speed
    DIR/report/                  figures, summary.json, report.html
    DIR/sweep.json               what was run, with each member's summary

A finished member is never recomputed or overwritten (``force`` restarts
everything); an interrupted one resumes from its checkpoint.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..types import DrumflowError
from . import tasks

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
    if not force and tasks.run_is_complete(member.path):
        return {"path": str(member.path), "status": "complete (kept)"}
    resume = member.path.exists() and not force
    try:
        summary = tasks.simulate_to_file(cfg, member.path, force=force, resume=resume, progress=progress,
                                         log=lambda m: None if not progress else print(m, file=sys.stderr))
    except DrumflowError:
        if not resume:
            raise
        # a file without a usable checkpoint (killed before settling ended): start it again
        summary = tasks.simulate_to_file(cfg, member.path, force=True, progress=progress)
    return {"path": str(member.path), "status": "simulated", "summary": summary}


def run_sweep(config, speeds: Sequence[float], runs: int, out, *, workers: int | None = None,
              scheduler: str | None = None, force: bool = False, analyze: bool = True,
              report: bool = True, progress: bool = True) -> dict:
    """Simulate every member (in parallel on dask when asked), then analyse per speed and report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    members = plan_sweep(speeds, runs, out, base_seed=config.seed)
    results = _map_members(config, members, workers, scheduler, force, progress)
    manifest = {"config": json.loads(config.to_json()), "speeds": list(map(float, speeds)), "runs": runs,
                "members": results}
    fields_files = []
    if analyze:
        for rpm in speeds:
            files = [m.path for m in members if m.rpm == float(rpm)]
            nc = out / f"fields_{_rpm_tag(rpm)}.nc"
            _, res = tasks.analyze_files(files, nc, force=True, progress=progress)
            fields_files.append(str(nc))
        manifest["fields"] = fields_files
    if report and fields_files:
        written = tasks.report_files(fields_files, out / "report", force=True, progress=progress)
        manifest["report"] = str(out / "report")
        manifest["report_files"] = len(written)
    (out / "sweep.json").write_text(json.dumps(manifest, indent=1, default=str))
    return manifest


def _map_members(config, members, workers, scheduler, force, progress) -> list[dict]:
    if workers is None and scheduler is None:
        from tqdm.auto import tqdm

        bar = tqdm(members, desc="sweep", unit="run", disable=not progress or len(members) < 2)
        return [_run_member(config, m, force, progress) for m in bar]
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:  # pragma: no cover - optional dependency
        raise DrumflowError("sweep: --workers/--scheduler need dask.distributed (pip install 'drumflow[sweep]')") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = client.map(_run_member, [config] * len(members), members, [force] * len(members),
                             [False] * len(members), pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        results: list[dict | None] = [None] * len(members)
        from tqdm.auto import tqdm

        with tqdm(total=len(members), desc="sweep", unit="run", disable=not progress) as bar:
            for fut in as_completed(futures):
                results[index[fut.key]] = fut.result()
                bar.update(1)
        return results  # type: ignore[return-value]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
