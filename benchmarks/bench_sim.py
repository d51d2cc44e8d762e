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


def profile(solver, cfg, steps: int) -> dict:
    """Mean ms per step spent in each part, the kernels called one by one as run_steps does."""
    import tempfile

    from drumflow.io import TrajectoryWriter
    from drumflow.sim import _nlgs
    from drumflow.sim._detect import detect_contacts, warm_start
    from drumflow.types import Drum, Frame

    from drumflow.sim._detect import filter_candidates

    st = solver.state
    n = st.position.shape[0]
    m = cfg.materials
    h, th = solver.h, solver.theta
    perm = solver._ordering()  # the solver's internal bead order
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    V = np.zeros((n + 1, 3))
    V[:n, :2] = st.velocity[perm]
    V[:n, 2] = st.spin[perm]
    rb = np.append(st.radius[perm], 0.0)
    im, iI = np.append(solver.inv_m[perm], 0.0), np.append(solver.inv_I[perm], 0.0)
    x = st.position[perm].copy()
    prev = solver._relabel(*solver.contacts(), inv, n, n)
    splits = solver._splits()
    alert = solver._alert()
    cell = 2.0 * float(st.radius.max()) + alert
    t = dict(predict=0.0, detection_verlet_filter=0.0, warm_start_and_assembly=0.0, domain_reorder=0.0,
             nlgs=0.0, update=0.0)
    t_build = time.perf_counter()
    cand = detect_contacts(x, rb, 0.0, 0.0, solver.R, alert + solver.skin, cell + solver.skin)
    t_build = time.perf_counter() - t_build
    clock = time.perf_counter
    for _ in range(steps + 1):  # the first step compiles nothing new but warms caches; not counted
        t0 = clock()
        V0 = V.copy()
        x_m = x + h * (1 - th) * V[:n, :2]
        V[:n, 0] += h * solver.gravity[0]
        V[:n, 1] += h * solver.gravity[1]
        t1 = clock()
        ci, cj, nx, nz, gap = filter_candidates(x_m, rb, 0.0, 0.0, solver.R, alert, cand[0], cand[1])
        t2 = clock()
        nc = ci.size
        C = np.empty((nc, 9))
        pn, pt = np.empty(nc), np.empty(nc)
        warm_start(ci, cj, prev[0], prev[1], prev[2], prev[3], pn, pt)
        _nlgs.assemble(ci, cj, nx, nz, gap, x_m, V0, V, rb, im, iI, 0.0, 0.0, solver.omega, h, th,
                       m.restitution_bead, m.restitution_wall, m.friction_bead, m.friction_wall, 0.0, 0.0, C)
        C[:, 7], C[:, 8] = pn, pt
        t3 = clock()
        # the warm-start impulses enter the velocities (one pass over the contacts, as in run_steps)
        px = pn * nx - pt * nz
        pz = pn * nz + pt * nx
        for body, sign in ((ci, 1.0), (cj, -1.0)):
            np.add.at(V[:, 0], body, sign * im[body] * px)
            np.add.at(V[:, 1], body, sign * im[body] * pz)
            np.add.at(V[:, 2], body, -rb[body] * iI[body] * pt)
        ta = clock()  # the numpy pass above stands for one numba pass in run_steps: not counted
        if splits.size:
            perm, starts = _nlgs.domain_order(ci, cj, x_m, splits, n)
            Cp, cip, cjp = C[perm], ci[perm], cj[perm]
            t4 = clock()
            _nlgs.nlgs_domains(starts, cip, cjp, Cp, V, rb, im, iI, solver.tol, solver.max_it, solver.relax)
            C[perm] = Cp
        else:
            t4 = ta
            _nlgs.nlgs(ci, cj, C, V, rb, im, iI, solver.tol, solver.max_it, solver.relax)
        t5 = clock()
        x = x_m + h * th * V[:n, :2]
        prev = (ci, cj, C[:, 7].copy(), C[:, 8].copy())
        t6 = clock()
        if _ == 0:
            continue
        for key, dt in zip(t, (t1 - t0, t2 - t1, t3 - t2, t4 - ta, t5 - t4, t6 - t5)):
            t[key] += dt
    res = {k: 1e3 * v / steps for k, v in t.items()}
    res["cell_list_rebuild_ms_per_chunk_of_50_steps"] = 1e3 * t_build
    with tempfile.TemporaryDirectory() as tmp:
        drum = Drum(radius=solver.R, omega=solver.omega)
        with TrajectoryWriter(Path(tmp) / "p.h5", drum, 2 * st.radius) as w:
            frame = Frame(step=0, time=0.0, position=x, velocity=V[:n, :2].copy(), angular_velocity=V[:n, 2].copy())
            t0 = clock()
            for k in range(20):
                w.write(Frame(step=k, time=k * h, position=frame.position, velocity=frame.velocity,
                              angular_velocity=frame.angular_velocity))
            res["output_ms_per_frame"] = 1e3 * (clock() - t0) / 20
    return res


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
    ap.add_argument("--profile", action="store_true",
                    help="also time the parts of a step (detection, assembly, NLGS, update, output)")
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
    if args.profile:
        out["profile_ms_per_step"] = profile(solver, cfg, steps=min(args.steps, 50))
    for k, v in out.items():
        print(f"{k:>30}: {v:.4g}" if isinstance(v, float) else f"{k:>30}: {v}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
