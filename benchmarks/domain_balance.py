"""How long each domain's sweep takes on its own thread, and the interface's after them.

The domain-parallel sweep waits, every sweep, for its slowest domain and then for the interface,
swept by one thread.  This times both with the CPU's cycle counter inside the threads, on one step
of a cached flowing state cut into 2 domains (the solver's packet sweep, ``solver.lanes = 4``, the
extrapolated sweep with no step, the interface's bodies prefetched as the solver does), and prints
per call: wall time per sweep, the mean cycles of each domain's and of the interface's sweep, and
the mean over the sweeps of (slowest domain / mean of the domains), the time lost waiting:

    NUMBA_THREADING_LAYER=omp python benchmarks/domain_balance.py benchmarks/.cache/flow_7183_*.npz --threads 2

``--swap`` gives each thread the other's domain (a slowness that follows the thread is its core's), and
``--packets N`` sweeps only each domain's first N packets (a slowness that stays when the table fits the
core's cache is not the cache's).

The cycle counter ticks at the constant TSC rate, not the core's clock; compare within one line.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--domains", type=int, default=2)
    ap.add_argument("--sweeps", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--swap", action="store_true",
                    help="thread t sweeps domain D-1-t: a slow domain that follows its thread is the core's")
    ap.add_argument("--packets", type=int, default=0,
                    help="sweep only the first N packets of each domain (its table N x 672 bytes): does a thread's "
                         "slowness go when its table fits its cache? (0: all)")
    args = ap.parse_args(argv)

    import numba
    from llvmlite import ir
    from numba import njit, prange, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    from drumflow.sim import _packets
    from drumflow.sim.step_problem import domain_split, packets_of, warm_started

    @intrinsic
    def cycles(typingctx):
        def codegen(context, builder, sig, args):
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                                "llvm.readcyclecounter")
            return builder.call(fn, [])
        return types.int64(), codegen

    @njit(parallel=True)
    def timed_sweeps(n_sweeps, ps, ends, pk, V, cyc, swap):
        n_dom = ps.shape[0] - 2
        for it in range(n_sweeps):
            for t in prange(n_dom):
                k = n_dom - 1 - np.int64(t) if swap else np.int64(t)  # the loop index is unsigned
                t0 = cycles()
                _packets._sweep_packets(ps[k], ends[k], False, pk, V, 1.0, False, 0.0, True)
                cyc[it, k] = cycles() - t0
            t0 = cycles()
            _packets._prefetch_bodies(ps[n_dom], ps[n_dom + 1], pk, V)
            _packets._sweep_packets(ps[n_dom], ps[n_dom + 1], False, pk, V, 1.0, False, 0.0, True)
            cyc[it, n_dom] = cycles() - t0

    numba.set_num_threads(args.threads)
    p, C0, V0 = warm_started(args.state)
    perm, starts = domain_split(p, args.domains)
    ps, pk, V4 = packets_of(p, C0, V0, perm, starts)
    ends = np.array([min(ps[k] + args.packets, ps[k + 1]) if args.packets > 0 else ps[k + 1]
                     for k in range(args.domains)], np.int64)
    cyc = np.zeros((max(args.sweeps, 2), args.domains + 1), np.int64)
    timed_sweeps(2, ps, ends, pk, V4, cyc, args.swap)  # compiles
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        timed_sweeps(args.sweeps, ps, ends, pk, V4, cyc, args.swap)
        wall = (time.perf_counter() - t0) / args.sweeps
        c = cyc[1:args.sweeps].astype(float)  # the first sweep of a call warms the caches
        dom = c[:, :args.domains]
        print(json.dumps({
            "machine": f"{platform.processor() or platform.machine()}", "threads": args.threads,
            "domains": args.domains, "swap": args.swap,
            "contacts": [int(starts[k + 1] - starts[k]) for k in range(args.domains + 1)],
            "wall_us_per_sweep": round(1e6 * wall, 2),
            "packets_per_domain": [int(ends[k] - ps[k]) for k in range(args.domains)],
            "domain_kcycles": [round(float(x) / 1e3, 1) for x in dom.mean(axis=0)],
            "interface_kcycles": round(float(c[:, -1].mean()) / 1e3, 2),
            "slowest_over_mean": round(float((dom.max(axis=1) / dom.mean(axis=1)).mean()), 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
