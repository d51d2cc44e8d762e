"""Planning and running a sweep: its members, the refusal of changed ones, the fields per point and speed."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from .. import pipeline
from .._atomic import write_text_atomic
from .._deprecation import alias_getattr
from ..pipeline import AnalysisOptions
from ..types import DrumflowError, speed_tag
from .executor import Executor
from .study import Axis, Point, check_points, points

__all__ = ["Member", "MemberResult", "MemberStatus", "plan_sweep", "run_sweep"]


@dataclass(frozen=True)
class Member:
    """One simulation of a sweep: speed (rpm), packing index, seed, output path, study point."""

    rpm: float
    index: int
    seed: int
    path: Path
    point: Point = Point()


class MemberStatus(StrEnum):
    """What a sweep did with a member (the ``status`` of sweep.json's members, docs/formats.md)."""

    SIMULATED = "simulated"       # simulated now (from scratch or resumed)
    KEPT = "complete (kept)"      # a finished run with the same configuration was already there


@dataclass(frozen=True)
class MemberResult:
    """The outcome of one member: its file, status, configuration hash and run summary."""

    path: Path
    status: MemberStatus
    config_hash: str
    summary: dict | None = None

    def to_dict(self) -> dict:
        """The member's entry of sweep.json."""
        d = {"path": str(self.path), "status": self.status.value}
        if self.summary is not None:
            d["summary"] = self.summary
        d["config_hash"] = self.config_hash
        return d


def _config_keys() -> list[str]:
    from ..sim import SimConfig

    return list(pipeline.flat_config(SimConfig().to_dict()))


def plan_sweep(speeds: Sequence[float], runs: int, out: Path, base_seed: int = 0,
               axes: Sequence[Axis] = (), flow: str = "drum") -> list[Member]:
    """The members of a sweep; packing k of every speed (and study point) uses seed base_seed + k.
    flow: the geometry's kind; a silo's or incline's folders are named after it (they do not turn)."""
    if runs < 1:
        raise DrumflowError(f"sweep: runs = {runs} is out of range: allowed [1, inf)")
    if not speeds:
        raise DrumflowError("sweep: no speed given")
    out = Path(out)
    return [Member(float(rpm), k, base_seed + k, out / p.tag / _flow_tag(flow, rpm) / f"run{k:02d}.h5", p)
            for p in points(axes, _config_keys()) for rpm in speeds for k in range(runs)]


def _member_config(config, member: Member):
    from ..sim import with_overrides

    return with_overrides(config, **member.point.as_dict(), **{"drum.rpm": member.rpm, "seed": member.seed})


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
            if exc.reason == DrumflowError.CORRUPT:
                log(f"{m.path}: {exc}; simulating it again")
                restart.append(True)
                continue
            if exc.reason == DrumflowError.LOCKED:
                raise DrumflowError(f"sweep: {exc} (another sweep into this directory?)") from None
            refused.append(str(exc))
            restart.append(False)
            continue
        restart.append(False)
    if refused:
        more = f" [{len(refused)} of {len(members)} members refused]" if len(refused) > 1 else ""
        raise DrumflowError(f"sweep: {refused[0]}{more}")
    return restart


def _run_member(config, member: Member, force: bool, progress: bool) -> MemberResult:
    cfg = _member_config(config, member)
    digest = pipeline.sim_config_hash(cfg)
    member.path.parent.mkdir(parents=True, exist_ok=True)
    if not force and pipeline.run_is_complete(member.path):
        pipeline.check_run_config(member.path, cfg, _REFUSAL)  # checked before the sweep started; again here
        return MemberResult(member.path, MemberStatus.KEPT, digest)
    resume = member.path.exists() and not force
    summary = pipeline.simulate_to_file(cfg, member.path, force=force, resume=resume, progress=progress,
                                        log=lambda m: None if not progress else print(m, file=sys.stderr))
    return MemberResult(member.path, MemberStatus.SIMULATED, digest, summary)


def _flow_tag(flow: str, rpm: float) -> str:
    """A member folder's name: the drum's speed (types.speed_tag), or the geometry's kind."""
    return speed_tag(rpm) if flow == "drum" else flow


def _fields_path(out: Path, point: Point, rpm: float, flow: str = "drum") -> Path:
    tag = _flow_tag(flow, rpm)
    return out / (f"fields_{point.tag}_{tag}.nc" if point.tag else f"fields_{tag}.nc")


def run_sweep(config, speeds: Sequence[float], runs: int, out, *, workers: int | None = None,
              scheduler: str | None = None, force: bool = False, analyze: bool = True,
              report: bool = True, progress: bool = True,
              analysis: AnalysisOptions = AnalysisOptions(), axes: Sequence[Axis] = (),
              report_formats: Sequence[str] = ("png", "pdf")) -> dict:
    """Simulate and coarse-grain every member (on dask when asked), analyse per point and speed, report.

    axes: the study's varied configuration keys (``drumflow.sweep.parse_set``); none for a
    sweep of speeds only.  analysis: the coarse-graining options, as for ``drumflow analyze``
    (the fields of a speed equal those of ``analyze`` on its members' files). report_formats: the
    report's figure formats.
    """
    out = Path(out)
    members = plan_sweep(speeds, runs, out, base_seed=config.seed, axes=axes, flow=config.kind)
    check_points(config, list(dict.fromkeys(m.point for m in members)))
    out.mkdir(parents=True, exist_ok=True)
    restart = _check_members(config, members, force, lambda m: print(m, file=sys.stderr) if progress else None)
    ex = Executor(workers, scheduler, progress)
    try:
        serial_progress = progress and ex.client is None and len(members) == 1
        results = ex.map(_run_member, [config] * len(members), members, restart,
                         [serial_progress] * len(members), desc="simulate")
        entries = [r.to_dict() | ({"point": m.point.as_dict()} if m.point.settings else {})
                   for m, r in zip(members, results)]
        manifest = {"config": json.loads(config.to_json()), "config_hash": pipeline.sim_config_hash(config),
                    "speeds": list(map(float, speeds)), "runs": runs, "analysis": analysis.to_dict(),
                    "members": entries}
        if axes:
            manifest["axes"] = [a.to_dict() for a in axes]
        fields_files = []
        if analyze:
            groups: dict[Path, list[int]] = {}
            for k, m in enumerate(members):
                groups.setdefault(_fields_path(out, m.point, m.rpm, config.kind), []).append(k)
            for nc, idx in groups.items():
                fresh = any(results[k].status is MemberStatus.SIMULATED for k in idx)
                expected = pipeline.fields_config_hash(analysis.to_dict(), pipeline._closure_dict(None),
                                                       [results[k].config_hash for k in idx])
                current = nc.exists() and pipeline.stored_fields_hash(nc) == expected
                if not (current and not fresh and not force):
                    # replaced only when its members changed (or with force): derived from them
                    pipeline.analyze_files([members[k].path for k in idx], nc, analysis, force=True,
                                           map_fn=ex.map)
                fields_files.append(str(nc))
            manifest["fields"] = fields_files
    finally:
        ex.close()
    if report and fields_files:
        written = pipeline.report_files(fields_files, out / "report", force=True, progress=progress,
                                        formats=tuple(report_formats))
        manifest["report"] = str(out / "report")
        manifest["report_files"] = len(written["files"])
    write_text_atomic(out / "sweep.json", json.dumps(manifest, indent=1, default=str))
    return manifest


# a speed's directory name is types.speed_tag (docs/formats.md, section 6); the old name, for one release
__getattr__ = alias_getattr(__name__, {"rpm_tag": ("drumflow.types.speed_tag", lambda: speed_tag)})
