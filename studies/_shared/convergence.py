"""One run of a convergence study: simulated into a file (resumable), coarse-grained, its scalars.

Shared by studies/convergence_study.py and studies/settle_straight_rotate_interleaved.py, whose
rows (docs/results.md, section 2) are these dicts; tests/test_scripts_smoke.py runs it.  Not part of
the installed package: the two scripts load it from this file (no ``sys.path`` edit), and it uses
drumflow's public API only.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

__all__ = ["observables", "run_one"]


def observables(fields) -> dict:
    """Scalars of one coarse-grained run (paper units), from the closure's "flow" step."""
    from drumflow.closure.flow import flow_step

    flow = flow_step(fields)
    return {
        "theta_deg": float(fields.theta_deg),
        "flowing_thickness_d": flow.flowing_thickness_d,
        "max_surface_speed": flow.max_surface_speed,
        "mean_T_flowing": flow.mean_T_flowing,
        "n_frames": int(fields.n_frames),
    }


def _summary(cfg, path: Path) -> dict:
    """The run's summary: read from a finished file, else from simulating (or resuming) it."""
    from drumflow import pipeline
    from drumflow.io import read_checkpoint

    if pipeline.run_is_complete(path):
        s = read_checkpoint(path).attrs.get("summary")
        return json.loads(s) if isinstance(s, str) else dict(s)
    return pipeline.simulate_to_file(cfg, path, resume=path.exists(), progress=True)


def run_one(cfg, path: Path) -> dict:
    """Simulate ``cfg`` into ``path`` (kept and reused when finished), coarse-grain it, and return its
    row: the observables, the solver settings and cost (sweeps per step, capped steps, overlaps / d,
    wall seconds per simulated second)."""
    from drumflow.coarse import coarse_grain
    from drumflow.io import read_trajectory

    t0 = time.perf_counter()
    summary = _summary(cfg, path)
    wall = time.perf_counter() - t0
    out = observables(coarse_grain([read_trajectory(path)]))
    sim_time = summary["steps"] * summary["dt"]
    s = cfg.solver
    out.update({
        "dt": s.dt, "seed": cfg.seed, "criterion": s.criterion,
        "tolerance": s.velocity_tolerance if s.criterion == "velocity" else s.tolerance,
        "domains": s.domains, "interleave": s.interleave, "acceleration": s.acceleration,
        "lanes": getattr(s, "lanes", 1), "mean_sweeps": summary["mean_iterations"],
        "capped_steps": summary["capped_steps"],
        "max_overlap_over_d": summary["max_overlap_over_d"],
        "mean_overlap_over_d": summary.get("mean_overlap_over_d"),
        "mean_contacts": summary["mean_contacts"],
        "wall_s_per_simulated_s": summary["wall_time_s"] / sim_time if sim_time else None,
        "this_call_wall_s": wall,
    })
    return out
