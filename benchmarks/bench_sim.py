"""Benchmark of the NSCD solver on a settled drum just after the rotation starts.

Prints (and with --json writes) seconds per simulated second, ms per step,
NLGS sweeps per step, contacts per step, ns per contact update, max overlap
/ d, with the settings (dt, tolerance, threads) and the machine.

    python benchmarks/bench_sim.py --preset paper --json bench.json
    python benchmarks/bench_sim.py --preset paper --threads 2 --state /tmp/paper_settled.npz

The settled packing is cached with --state (settling the paper drum takes a
few minutes); timing starts after --warmup steps of rotation.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"platform": platform.platform(), "cpu": cpu, "cpu_count": os.cpu_count(),
            "python": platform.python_version()}


def _layer() -> str:
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return "none used"


def settled(cfg, state_path: Path | None):
    from drumflow.sim import Simulation

    if state_path and state_path.exists():
        data = np.load(state_path, allow_pickle=False)
        arrays = {k: data[k] for k in data.files if k != "attrs"}
        attrs = json.loads(str(data["attrs"]))
        sim = Simulation.from_checkpoint(arrays, attrs)
        if sim.state.position.shape[0] == cfg.beads.count:
            return sim
    sim = Simulation(cfg)
    sim.settle()
    if state_path:
        arrays, attrs = sim.checkpoint()
        np.savez(state_path, attrs=json.dumps(attrs), **arrays)
    return sim


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", choices=["paper", "quick"])
    ap.add_argument("--rpm", type=float, default=None)
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--tolerance", type=float, default=None)
    ap.add_argument("--relaxation", type=float, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--domains", type=int, default=None, help="NLGS domains (default: the config's)")
    ap.add_argument("--warmup", type=int, default=200, help="rotation steps before timing")
    ap.add_argument("--steps", type=int, default=300, help="timed steps")
    ap.add_argument("--state", type=Path, default=None, help="cache of the settled packing (.npz)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    import numba

    from drumflow.sim import preset, with_overrides

    numba.set_num_threads(max(1, args.threads))
    cfg = with_overrides(preset(args.preset), **{"drum.rpm": args.rpm, "solver.dt": args.dt,
                                                 "solver.tolerance": args.tolerance,
                                                 "solver.relaxation": args.relaxation,
                                                 "solver.threads": args.threads,
                                                 "solver.domains": args.domains})
    sim = settled(cfg, args.state)
    # the cached packing may come from another dt/tolerance: rebuild the solver on this config
    from drumflow.sim import Solver

    ci, cj, pn, pt = sim.solver.contacts()
    solver = Solver(cfg, sim.state, omega=cfg.drum.omega)
    solver.set_contacts(ci, cj, pn, pt)
    solver.advance(args.warmup)
    s0 = (solver.stats.steps, solver.stats.iterations, solver.stats.contacts, solver.stats.capped)
    solver.stats.max_overlap = 0.0
    t0 = time.perf_counter()
    solver.advance(args.steps)
    wall = time.perf_counter() - t0
    st = solver.stats
    steps = st.steps - s0[0]
    sweeps = (st.iterations - s0[1]) / steps
    contacts = (st.contacts - s0[2]) / steps
    d = 2.0 * float(sim.state.radius.mean())
    out = {
        "preset": args.preset,
        "beads": int(sim.state.radius.size),
        "rpm": cfg.drum.rpm,
        "dt_s": cfg.solver.dt,
        "tolerance": cfg.solver.tolerance,
        "relaxation": cfg.solver.relaxation,
        "threads": numba.get_num_threads(),
        "domains": cfg.solver.domains,
        "threading_layer": _layer(),
        "timed_steps": steps,
        "warmup_steps": args.warmup,
        "ms_per_step": 1e3 * wall / steps,
        "seconds_per_simulated_second": wall / (steps * cfg.solver.dt),
        "nlgs_sweeps_per_step": sweeps,
        "capped_steps": st.capped - s0[3],
        "contacts_per_step": contacts,
        "ns_per_contact_update": 1e9 * wall / (steps * sweeps * contacts),
        "max_overlap_over_d": st.max_overlap / d,
        "machine": machine(),
    }
    for k, v in out.items():
        print(f"{k:>30}: {v:.4g}" if isinstance(v, float) else f"{k:>30}: {v}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
