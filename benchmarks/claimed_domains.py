"""Prototype: many independent domains claimed by whichever thread is free, against 2 static domains.

A domain sweep waits, every sweep, for its slower thread (docs/results/performance.md 3n: on the 2-core
virtual machine the second thread runs the interleaved sweep 9-50 % slower in some minutes).  With D
domains along x (D fixed, not the thread count) the domains share no bead, so they can be swept in any
order by any thread; the interfaces between neighbours k|k+1 fall into two colours (k even, k odd) whose
members share no bead either; contacts across more than one boundary go last, on one thread.  Each
of the three parallel phases of a sweep hands its groups out through an atomic counter ("claimed"), or,
on 2 threads, from both ends, thread 0 from the front and thread 1 from the back until they meet
("two_ended": each thread keeps sweeping the same groups, in its cache, and only those where they meet
move with the threads' speeds).  The result
does not depend on which thread sweeps which group (checked here against one thread, bit for bit), but
the order differs from the 2-domain sweep's.  The groups are the solver's own (``solver.interfaces =
"coloured"``, whose sweep hands its phases out from both ends on 2 threads; its whole step timed against
the default's: docs/results/performance.md 3o); this script times the packet sweep alone.

    NUMBA_THREADING_LAYER=omp python benchmarks/claimed_domains.py benchmarks/.cache/flow_7183_*.npz \
        --domains 8 --min-stretch 512

Prints JSON lines: the sizes of the groups and the bit-for-bit checks, then per round the wall time per
sweep of the 2 static domains (the solver's sweep: the domains in parallel, the interface after) and of
the D domains claimed and two-ended, on --threads threads (two-ended: 2), alternated.  The packet
sweep without the extrapolation's step (one call per group).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--domains", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--sweeps", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--min-stretch", type=int, default=None,
                    help="contacts per interleaved stretch at least (default: the solver's; 8 domains of the paper "
                         "drum need 512 for 4 stretches each, else their packets are solved lane by lane)")
    args = ap.parse_args(argv)

    import numba
    from numba import njit, prange

    from drumflow.sim import _nlgs, _packets
    from drumflow.sim._atomics import fetch_add
    from drumflow.sim._sweep_sums import TWO_ENDED, end_phase, group_of
    from drumflow.sim.step_problem import domain_split, packets_of, warm_started

    @njit(parallel=True)
    def two_ended_sweeps(n_sweeps, ps, n_dom, n_even, n_odd, pk, V):
        """2 threads: thread 0 takes the groups of a phase from the front, thread 1 from the back, each
        until it meets a group the other took (the solver's own claim, _sweep_sums.group_of); so each
        sweeps the same groups sweep after sweep (its cache keeps them), and only the groups where they
        meet move with the threads' speeds."""
        flags = np.zeros((ps.shape[0] - 1) * 8, np.int64)  # one cache line per group
        phases = ((0, n_dom), (n_dom, n_dom + n_even), (n_dom + n_even, n_dom + n_even + n_odd))
        for _ in range(n_sweeps):
            for f in range(3):
                first, end = phases[f]
                for t in prange(2):
                    for a in range(end - first):
                        g = group_of(TWO_ENDED, t, a, first, end, flags)
                        if g < 0:
                            break
                        sweep(ps, g, pk, V)
                end_phase(TWO_ENDED, first, end, flags)
            sweep(ps, ps.shape[0] - 2, pk, V)

    @njit(inline="always")
    def sweep(ps, g, pk, V):
        _packets._sweep_packets(ps[g], ps[g + 1], False, pk, V, 1.0, False, 0.0, True)

    @njit(parallel=True)
    def static_sweeps(n_sweeps, ps, pk, V):
        n_dom = ps.shape[0] - 2
        for _ in range(n_sweeps):
            for k in prange(n_dom):
                sweep(ps, k, pk, V)
            sweep(ps, n_dom, pk, V)

    @njit(parallel=True)
    def claimed_sweeps(n_sweeps, ps, n_dom, n_even, n_odd, pk, V, n_threads):
        counters = np.zeros(3 * n_sweeps * 8, np.int64)  # one cache line per phase and sweep
        phases = ((0, n_dom), (n_dom, n_dom + n_even), (n_dom + n_even, n_dom + n_even + n_odd))
        for it in range(n_sweeps):
            for f in range(3):
                first, end = phases[f]
                slot = (3 * it + f) * 8
                for _t in prange(n_threads):
                    while True:
                        g = first + fetch_add(counters, slot, 1)
                        if g >= end:
                            break
                        sweep(ps, g, pk, V)
            sweep(ps, ps.shape[0] - 2, pk, V)  # the contacts across more than one boundary

    p, C0, V0 = warm_started(args.state)
    perm2, starts2 = domain_split(p, 2)
    ps2, pk2, V2 = packets_of(p, C0, V0, perm2, starts2)
    # the solver's coloured grouping (solver.interfaces = "coloured"): the domains, the even boundaries, the
    # odd ones, then the contacts across more than one boundary
    order, starts = domain_split(p, args.domains, min_stretch=args.min_stretch, coloured=True)
    phases = _nlgs.group_phases(args.domains, True)
    n_dom, n_even, n_odd = args.domains, int(phases[2] - phases[1]), int(phases[3] - phases[2])
    psD, pkD, VD = packets_of(p, C0, V0, order, starts, phases)

    # the claimed sweep gives the same velocities on any thread count (bit for bit)
    numba.set_num_threads(1)
    one = VD.copy()
    claimed_sweeps(3, psD, n_dom, n_even, n_odd, pkD.__class__(*[a.copy() for a in pkD]), one, 1)
    numba.set_num_threads(args.threads)
    many = VD.copy()
    claimed_sweeps(3, psD, n_dom, n_even, n_odd, pkD.__class__(*[a.copy() for a in pkD]), many, args.threads)
    sizes = np.diff(starts)
    print(json.dumps({"domains": args.domains, "threads": args.threads, "bit_for_bit_against_one_thread":
                      bool((one == many).all()), "contacts_in_domains": int(sizes[:n_dom].sum()),
                      "contacts_in_interfaces": int(sizes[n_dom:-1].sum()), "contacts_across_more": int(sizes[-1]),
                      "interface_contacts_of_2_domains": int(starts2[3] - starts2[2]),
                      "packets_lane_by_lane": [int((pk2.real[:ps2[-1]] > 0).sum()),
                                               int((pkD.real[:psD[-1]] > 0).sum())]}))
    two = VD.copy()
    two_ended_sweeps(3, psD, n_dom, n_even, n_odd, pkD.__class__(*[a.copy() for a in pkD]), two)
    print(json.dumps({"two_ended_bit_for_bit_against_one_thread": bool((one == two).all())}))
    static_sweeps(2, ps2, pk2, V2.copy())
    claimed_sweeps(2, psD, n_dom, n_even, n_odd, pkD, VD.copy(), args.threads)
    for r in range(args.rounds):
        row = {"round": r}
        for name in ("static_2", f"claimed_{args.domains}", f"two_ended_{args.domains}"):
            t0 = time.perf_counter()
            if name == "static_2":
                static_sweeps(args.sweeps, ps2, pk2, V2)
            elif name.startswith("claimed"):
                claimed_sweeps(args.sweeps, psD, n_dom, n_even, n_odd, pkD, VD, args.threads)
            else:
                two_ended_sweeps(args.sweeps, psD, n_dom, n_even, n_odd, pkD, VD)
            row[f"{name}_us_per_sweep"] = round(1e6 * (time.perf_counter() - t0) / args.sweeps, 1)
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
