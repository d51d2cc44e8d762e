"""Time each kernel of one solver step alone, on a step rebuilt from a cached flowing state.

The solver's phase timers (``time_from_cache.py --profile``) say how a step's time splits into
seven phases; this script goes one level down, to the kernels each phase calls, so that the serial
parts left in a step can be found and their gain from threads measured:

    python benchmarks/step_phases.py benchmarks/.cache/flow_7183_*.npz --threads 1 2

Every kernel runs on the same inputs (the step after the cached state and 50 more steps), --repeat
times; the JSON line per thread count gives the median and best ms per call.  The Python layer of
a 50-step chunk (renumbering, relabelling the contact lists, splits) is timed as one call and
reported per step.  The sweeps are not timed here (``time_from_cache.py`` does).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def _timed(fn, repeat):
    """(median, best) wall time of fn() in ms over ``repeat`` calls, after one untimed call."""
    fn()
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t)), 1e3 * float(min(t))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--domains", type=int, default=2)
    ap.add_argument("--interleave", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args(argv)

    import numba

    from drumflow.sim import _detect, _nlgs
    from drumflow.sim.step_problem import rebuild_step

    p = rebuild_step(args.state)
    s = p.solver
    n = p.n
    x, x_m, V0, V, rb = p.x, p.x_m, p.V0, p.V, p.rb
    alert = p.alert
    d_max = 2.0 * float(s.state.radius.max())
    cand_i, cand_j = p.cand_i, p.cand_j
    ci, cj, nx, nz, gap = p.ci, p.cj, p.nx, p.nz, p.gap
    nc = ci.shape[0]
    inv = p.inv
    prev = s._relabel(*p.last, inv, n)
    pn = np.empty(nc)
    pt = np.empty(nc)
    C = np.empty((nc, _nlgs.N_COLS))
    prm = s._step_params(alert)
    bodies = _nlgs.Bodies(x=x, V=V, rb=rb, im=p.im, iI=p.iI)
    found = _nlgs.Contacts(i=ci, j=cj, nx=nx, nz=nz, gap=gap)
    s_dom = args.domains
    q = np.arange(1, s_dom) / s_dom
    splits = np.ascontiguousarray(np.quantile(x[:, 0], q)) if s_dom > 1 else np.empty(0)

    def assemble():
        _nlgs.assemble(found, x_m, V0, bodies, prm, C)

    _detect.warm_start(ci, cj, *prev, pn, pt)
    assemble()
    perm, starts = _nlgs.domain_order(ci, cj, x_m, splits, n, _nlgs.ORDER_LIST, 0.0, 1.0, args.interleave,
                                      s.MIN_STRETCH)
    Cp, cip, cjp = np.empty_like(C), np.empty_like(ci), np.empty_like(cj)
    _nlgs.gather(perm, C, ci, cj, Cp, cip, cjp)
    overlap = np.empty(nc)
    table = _nlgs.SweepTable(perm=perm, C=Cp, i=cip, j=cjp)
    x_out = x.copy()
    walls = _detect.wall_table_of_drum(0.0, 0.0, s.R)
    grid = _detect.grid_of((-s.R, -s.R, s.R, s.R), d_max + alert + s.skin, 0.0)
    part = np.empty((n, _detect._PER_BEAD + 1), np.int64)
    x_shifted = x_m - 0.6 * s.skin / np.sqrt(2.0)
    kernels = {
        "predict": lambda: _nlgs.predict(bodies._replace(x=x.copy(), V=V.copy()), x_m.copy(), V0, prm),
        "max_displacement": lambda: _detect.max_displacement(x_m, x),
        # the list's test where the largest displacement is past half the skin (every bead moved by
        # 0.6 skin the same way: the binned bound over all cells, which holds)
        "verlet_holds (binned)": lambda: _detect.verlet_holds(
            x_m, x_shifted, rb, walls, 0.0, *grid, d_max + alert + s.skin, alert, s.skin),
        # the solver's call: its scratch kept from one rebuild to the next (a fresh one costs a page
        # fault per 4 kB, 0.6 ms here)
        "candidate_pairs (one rebuild)": lambda: _detect.candidate_pairs_into(
            x_m, rb, walls, 0.0, *grid, alert + s.skin, d_max + alert + s.skin, part),
        "filter_candidates": lambda: _detect.filter_candidates(x_m, rb, 0.0, 0.0, s.R, alert, cand_i, cand_j),
        "warm_start (match)": lambda: _detect.warm_start(ci, cj, *prev, pn, pt),
        "assemble": assemble,
        "apply_warm_start": lambda: _nlgs.apply_warm_start(C, _nlgs.ContactList(ci, cj, pn, pt),
                                                           bodies._replace(V=V.copy()), max(args.domains, 1)),
        "domain_order": lambda: _nlgs.domain_order(ci, cj, x_m, splits, n, _nlgs.ORDER_LIST, 0.0, 1.0,
                                                   args.interleave, s.MIN_STRETCH),
        "gather": lambda: _nlgs.gather(perm, C, ci, cj, Cp, cip, cjp),
        "finish": lambda: _nlgs.finish(table, bodies._replace(x=x_out), x_m, gap, prm, pn.copy(), pt.copy(),
                                       overlap),
    }

    def python_layer():  # what Solver._advance does per chunk around the numba call
        s._alert()
        s._splits()
        perm_, inv_, _ = s._packed()
        s._relabel(*p.last, inv_, n)
        s._relabel(*prev, perm_, n)

    for threads in args.threads:
        numba.set_num_threads(threads)
        rows = {name: _timed(fn, args.repeat) for name, fn in kernels.items()}
        med, best = _timed(python_layer, max(5, args.repeat // 5))
        rows["python layer (per step of a 50-step chunk)"] = (med / s.CHUNK, best / s.CHUNK)
        print(json.dumps({
            "machine": f"{platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} cores",
            "threads": threads, "domains": args.domains, "interleave": args.interleave, "beads": n,
            "contacts": int(nc), "candidates": int(cand_i.shape[0]),
            "ms_median_best": {k: [round(a, 4), round(c, 4)] for k, (a, c) in rows.items()},
        }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
