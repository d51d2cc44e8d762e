"""What hiding the interface's sweep would gain: a prototype of "boundary first, interface claimed".

The solver sweeps its 2 domains in parallel, then the interface (the contacts between them) on one
thread while the other waits.  Were each domain's contacts that touch an interface bead swept first
(its boundary), the interface could be swept by whichever thread sees both boundaries done, while the
other goes on with its interior: the interface shares no bead with the interiors, so any thread may
sweep it at any time after the boundaries, and the result is the same Gauss-Seidel sweep, of the order
boundary 0, boundary 1, interface, interiors (an order other than the solver's: it would change the
trajectories, and need the paired test of docs/results/convergence.md 2c).

Both ways sweep one step of a cached flowing state here, in that same order, from the same start,
for --sweeps sweeps (the packet sweep, extrapolated, no step between sweeps): "waiting" as the solver
does (the interface after the domains' parallel loop), "claimed" with the interface taken, through
atomic counters, by the first thread to find both boundaries done while it is not behind the other
in its interior (so that the faster core takes it).  Their velocities must agree
bit for bit; then the two are timed alternately.  One JSON line per round:

    NUMBA_THREADING_LAYER=omp python benchmarks/interface_claim.py benchmarks/.cache/flow_7183_*.npz --threads 2
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

# slots of the counters' array, each on its own cache line (8 int64): boundaries done, interface
# taken, then each thread's progress through its interior (parts per million)
_LINE = 8
_DONE, _TAKEN, _PROGRESS = 0, _LINE, 2 * _LINE


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--sweeps", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--slice", type=int, default=256, help="interior packets between two looks at the counters")
    args = ap.parse_args(argv)

    import numba
    from numba import njit, prange

    from drumflow.sim import _packets
    from drumflow.sim._atomics import fetch_add, load_acquire as load
    from drumflow.sim.step_problem import domain_split, packets_of, warm_started

    @njit(inline="always")
    def sweep(lo, hi, pk, V):
        _packets._sweep_packets(lo, hi, False, pk, V, 1.0, False, 0.0, True)

    @njit(inline="always")
    def try_interface(flags, k, ps, pk, V, force):
        """Sweep the interface if both boundaries are done, nobody has taken it, and this thread is
        not behind the other in its interior (force: at the end of the interior, whatever the other)."""
        if load(flags, _TAKEN) != 0 or load(flags, _DONE) != 2:
            return
        if not force and load(flags, _PROGRESS + _LINE * k) < load(flags, _PROGRESS + _LINE * (1 - k)):
            return
        if fetch_add(flags, _TAKEN, 1) == 0:
            sweep(ps[4], ps[5], pk, V)

    @njit(parallel=True)
    def waiting(n_sweeps, ps, pk, V):
        for _ in range(n_sweeps):
            for t in prange(2):
                k = np.int64(t)
                sweep(ps[2 * k], ps[2 * k + 2], pk, V)  # boundary, then interior
            sweep(ps[4], ps[5], pk, V)

    @njit(parallel=True)
    def claimed(n_sweeps, ps, pk, V, flags, step):
        for _ in range(n_sweeps):
            flags[:] = 0  # boundaries done, interface taken, each thread's progress (parts per million)
            for t in prange(2):
                k = np.int64(t)
                sweep(ps[2 * k], ps[2 * k + 1], pk, V)  # the boundary
                fetch_add(flags, _DONE, 1)
                lo, hi = ps[2 * k + 1], ps[2 * k + 2]
                b = lo
                done = 0
                while b < hi:  # the interior, looking at the counters every few packets
                    e = min(b + step, hi)
                    sweep(b, e, pk, V)
                    b = e
                    now = (b - lo) * 1_000_000 // max(hi - lo, 1)
                    fetch_add(flags, _PROGRESS + _LINE * k, now - done)
                    done = now
                    try_interface(flags, k, ps, pk, V, False)
                try_interface(flags, k, ps, pk, V, True)
                # a thread never waits: when it finishes before the other's boundary, the other,
                # finding both done, sweeps the interface (on one thread: iteration 1, after 0)

    numba.set_num_threads(args.threads)
    p, C0, V0 = warm_started(args.state)
    perm, starts = domain_split(p, 2)
    iface = perm[starts[2]:starts[3]]
    touched = np.zeros(p.V.shape[0], bool)
    touched[p.ci[iface]] = True
    touched[p.cj[iface]] = True
    touched[p.n:] = False  # walls: never moved by a sweep
    groups = []
    for k in range(2):  # each domain: its boundary (contacts touching an interface bead) first
        seg = perm[starts[k]:starts[k + 1]]
        edge = touched[p.ci[seg]] | touched[p.cj[seg]]
        groups += [seg[edge], seg[~edge]]
    groups.append(iface)
    order = np.concatenate(groups)
    starts5 = np.concatenate([[0], np.cumsum([g.size for g in groups])]).astype(np.int64)
    ps, pk0, V4 = packets_of(p, C0, V0, order, starts5)
    flags = np.zeros(4 * _LINE, np.int64)

    def fresh():
        return _packets.Packets(*(a.copy() for a in pk0)), V4.copy()

    pa, va = fresh()
    waiting(3, ps, pa, va)
    pb, vb = fresh()
    claimed(3, ps, pb, vb, flags, args.slice)
    if not np.array_equal(va, vb):
        raise SystemExit("the claimed interface changed the sweep: the velocities differ")
    sizes = [int(g.size) for g in groups]
    for r in range(args.rounds):
        row = {"machine": platform.processor() or platform.machine(), "threads": args.threads,
               "contacts": {"boundary": sizes[0:4:2], "interior": sizes[1:4:2], "interface": sizes[4]}, "round": r}
        for name in ("waiting", "claimed"):
            pk, V = fresh()
            t0 = time.perf_counter()
            if name == "waiting":
                waiting(args.sweeps, ps, pk, V)
            else:
                claimed(args.sweeps, ps, pk, V, flags, args.slice)
            row[f"{name}_us_per_sweep"] = round(1e6 * (time.perf_counter() - t0) / args.sweeps, 2)
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
