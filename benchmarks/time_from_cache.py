"""Time N solver steps from a cached flowing state with whatever drumflow is first on the path.

For before/after comparisons of two source trees on the same state, in one sitting:

    python benchmarks/bench_sim.py --preset paper              # writes benchmarks/.cache/flow_*.npz
    git archive OLD_COMMIT | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old python benchmarks/time_from_cache.py benchmarks/.cache/flow_7183_*.npz \
        --threads 2 --domains 2
    python benchmarks/time_from_cache.py benchmarks/.cache/flow_7183_*.npz --threads 2 --domains 2

Solver keys of the cached configuration that the older tree does not know are dropped, so a
state cached by a newer version can be timed by an older one.  Prints one JSON line: ms per
step (the median of --repeat runs, and the best), sweeps per step, contacts, ns per contact update,
Verlet-list rebuilds, max overlap / d.  This machine's timings vary by up to 30 % from run to run
(other tenants), so compare medians of several repeats taken in one sitting.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--steps", type=int, default=400, help="timed steps")
    ap.add_argument("--repeat", type=int, default=1,
                    help="time the same steps this many times from the cached state; ms_per_step is the median")
    ap.add_argument("--warmup", type=int, default=50, help="steps run first (compiles), not timed")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--domains", type=int, default=1)
    ap.add_argument("--tolerance", type=float, default=None, help="NLGS tolerance (default: the cached one)")
    ap.add_argument("--interleave", type=int, default=None,
                    help="stretches each domain's sweep alternates between (default: the solver's)")
    ap.add_argument("--acceleration", default=None,
                    help='solver.acceleration, "none" or "anderson" (default: the cached one)')
    ap.add_argument("--lanes", type=int, default=None,
                    help="solver.lanes: contacts solved at once by the sweep, 1 or 4 (default: the solver's)")
    ap.add_argument("--interfaces", default=None,
                    help='solver.interfaces, "one" or "coloured" (default: the cached one)')
    ap.add_argument("--min-stretch", type=int, default=None,
                    help="contacts per interleaved stretch at least (Solver.MIN_STRETCH; default: the solver's)")
    ap.add_argument("--profile", action="store_true", help="also report the solver's phase timers (ms per step)")
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin in mean diameters (default: the solver's)")
    ap.add_argument("--chunk", type=int, default=None,
                    help="steps per numba call (Solver.CHUNK; default: the solver's); changes the trajectories")
    ap.add_argument("--no-load", action="store_true",
                    help="do not sum the contact load (stress, wall force): the settle and transient phases of a run")
    args = ap.parse_args(argv)

    import numba

    import drumflow
    from drumflow import sim as drumflow_sim
    from drumflow.sim import Simulation
    from drumflow.sim.config import SolverConfig

    data = np.load(args.state, allow_pickle=False)
    arrays = {k: data[k] for k in data.files if k not in ("attrs", "info")}
    attrs = json.loads(str(data["attrs"]))
    cfg = json.loads(attrs["config"])
    known = {f.name for f in dataclasses.fields(SolverConfig)}
    cfg["solver"] = {k: v for k, v in cfg["solver"].items() if k in known}
    cfg["solver"].update(threads=args.threads, domains=args.domains)
    if args.tolerance is not None:
        cfg["solver"]["tolerance"] = args.tolerance
    if args.interleave is not None:
        if "interleave" in known:
            cfg["solver"]["interleave"] = args.interleave
        elif args.interleave != 1:  # a tree from before the setting sweeps straight through
            raise SystemExit("--interleave: this source tree's solver has no interleave setting")
    if args.lanes is not None:
        if "lanes" in known:
            cfg["solver"]["lanes"] = args.lanes
        elif args.lanes != 1:
            raise SystemExit("--lanes: this source tree's solver has no lanes setting")
    if args.acceleration is not None:
        if "acceleration" in known:
            cfg["solver"]["acceleration"] = args.acceleration
        elif args.acceleration != "none":  # a tree from before the setting runs the plain sweeps
            raise SystemExit("--acceleration: this source tree's solver has no acceleration setting")
    if args.interfaces is not None:
        if "interfaces" in known:
            cfg["solver"]["interfaces"] = args.interfaces
        elif args.interfaces != "one":  # a tree from before the setting sweeps one interface
            raise SystemExit("--interfaces: this source tree's solver has no interfaces setting")
    attrs["config"] = json.dumps(cfg)
    numba.set_num_threads(args.threads)
    walls = []
    for _ in range(args.repeat):  # each repeat starts again from the cached state: the same work
        typed = getattr(drumflow_sim, "RunCheckpoint", None)  # older source trees took (arrays, attrs)
        sim = (Simulation.from_checkpoint(typed.from_store(arrays, attrs)) if typed is not None
               else Simulation.from_checkpoint(arrays, attrs))
        solver = sim.solver
        solver.omega = sim.config.drum.omega
        d = 2.0 * float(sim.state.radius.mean())
        if args.skin is not None:
            solver.skin = args.skin * d
        if args.no_load:
            solver.measure_load = False
        if args.chunk is not None:
            solver.CHUNK = args.chunk
        if args.min_stretch is not None:
            solver.MIN_STRETCH = args.min_stretch
        # the warm-up profiled too, then its times dropped: the first clock read of a process enters
        # Python once (objmode), 40-55 ms, which the timed steps' "other" would take as theirs
        solver.profile = args.profile
        solver.advance(args.warmup)
        if args.profile:
            t = solver.timers
            if dataclasses.is_dataclass(t):
                solver.timers = type(t)()
            else:  # older trees: an array
                t[:] = 0.0
        rebuilds0 = getattr(solver, "list_rebuilds", -1)
        s0 = (solver.stats.steps, solver.stats.iterations, solver.stats.contacts)
        t0 = time.perf_counter()
        solver.advance(args.steps)
        walls.append(time.perf_counter() - t0)
    n = solver.stats.steps - s0[0]
    wall = float(np.median(walls))
    sweeps = (solver.stats.iterations - s0[1]) / n
    contacts = (solver.stats.contacts - s0[2]) / n
    phases = {}
    if args.profile:
        from drumflow.sim import _nlgs

        t = solver.timers  # a PhaseTimes; in older trees an array in PHASE_NAMES order
        seconds = dataclasses.asdict(t) if dataclasses.is_dataclass(t) else dict(zip(_nlgs.PHASE_NAMES, t))
        prof = {k: 1e3 * float(v) / n for k, v in seconds.items()}
        # "other": the Python layer between the numba calls (the last run's wall time minus the phases)
        prof["other"] = 1e3 * walls[-1] / n - sum(prof.values())
        phases = {"profile_ms_per_step_last_run": {k: round(v, 4) for k, v in prof.items()}}
    print(json.dumps({
        "source": drumflow.__file__, "threads": args.threads, "domains": args.domains,
        "tolerance": sim.config.solver.tolerance,
        "interleave": getattr(sim.config.solver, "interleave", 1),
        "acceleration": getattr(sim.config.solver, "acceleration", "none"),
        "lanes": getattr(sim.config.solver, "lanes", 1), "skin_d": solver.skin / d,
        "interfaces": getattr(sim.config.solver, "interfaces", "one"),
        "min_stretch": getattr(solver, "MIN_STRETCH", None),
        "contact_load": getattr(solver, "measure_load", False), "chunk": solver.CHUNK,
        "ms_per_step": 1e3 * wall / n, "ms_per_step_best": 1e3 * min(walls) / n,
        "ms_per_step_runs": [round(1e3 * w / n, 3) for w in walls],
        "sweeps": sweeps, "contacts": contacts,
        "ns_per_update": 1e9 * wall / (n * sweeps * contacts),
        "rebuilds": getattr(solver, "list_rebuilds", -1) - rebuilds0,
        "max_overlap_d": solver.stats.max_overlap / d, **phases,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
