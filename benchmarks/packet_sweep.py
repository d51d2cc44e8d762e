"""Time the sweep four contacts at a time (solver.lanes = 4) against one at a time, per contact update.

Both kernels sweep the same step of a cached flowing state on one thread, one domain, from the same
warm-started table, for a fixed number of sweeps: the solver's scalar sweep
(``drumflow.sim._nlgs._sweep_extrapolated``, or ``_sweep`` with ``--plain``) over the interleaved
order, and the packet sweep of ``drumflow.sim._packets`` over the packets of that order.  Before
timing, three sweeps of both are compared (they are the same Gauss-Seidel sweep, to rounding).  Prints
one JSON line per interleave: ns per update (median and best of --repeat calls), the packets solved
lane by lane.  Alternate runs on an otherwise idle machine:

    NUMBA_THREADING_LAYER=omp python benchmarks/packet_sweep.py benchmarks/.cache/flow_7183_*.npz --interleave 4 8 16

With ``--working-set N ...`` the packet sweep is also timed over the first N packets of the table
only, as many updates: what the sweep would cost if its table fitted the core's caches.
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
    ap.add_argument("--sweeps", type=int, default=40, help="sweeps per call (the default solver needs about 39)")
    ap.add_argument("--interleave", type=int, nargs="+", default=[4], help="stretches (4 or more for vector packets)")
    ap.add_argument("--plain", action="store_true", help="the plain sweeps instead of the extrapolated ones")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--working-set", type=int, nargs="*", default=[], metavar="N",
                    help="also time the packet sweep over the first N packets only (as many updates): ns per "
                         "update against the size of the table it streams (one JSON line per N)")
    args = ap.parse_args(argv)

    import numba
    from numba import njit

    from drumflow.sim import _nlgs, _packets
    from drumflow.sim.step_problem import rebuild_step, warm_impulses, with_warm_start

    @njit
    def scalar_sweeps(n, ci, cj, C, V, rb, im, iI, fd, extrapolated):
        fd[:, :] = 0.0
        s = (0.0, 0.0, 0.0, 0.0, 0.0)
        for _ in range(n):
            if extrapolated:  # gamma 0: the step of the velocities is not part of the kernel
                s = _nlgs._sweep_extrapolated(0, ci.shape[0], False, ci, cj, C, V, rb, im, iI, 1.0, False, 0.0, fd)
            else:
                a = _nlgs._sweep(0, ci.shape[0], False, ci, cj, C, V, rb, im, iI, 1.0)
                s = (a[0], a[1], a[2], 0.0, 0.0)
        return s

    @njit
    def packet_sweeps(n, nb, pk, V, extrapolated):
        s = (0.0, 0.0, 0.0, 0.0, 0.0)
        for _ in range(n):
            s = _packets._sweep_packets(0, nb, False, pk, V, 1.0, False, 0.0, extrapolated)
        return s

    numba.set_num_threads(1)
    p = rebuild_step(args.state)
    pn, pt, _ = warm_impulses(p, p.last)
    C0, V0 = with_warm_start(p, pn, pt)
    bodies = _nlgs.Bodies(x=None, V=None, rb=p.rb, im=p.im, iI=p.iI)
    extrapolated = not args.plain
    for k in args.interleave:
        perm, starts = _nlgs.domain_order(p.ci, p.cj, p.x_m, np.empty(0), p.n, _nlgs.ORDER_LIST, 0.0, 1.0, k,
                                          p.solver.MIN_STRETCH)
        Cp, cip, cjp = np.empty_like(C0), np.empty_like(p.ci), np.empty_like(p.cj)
        _nlgs.gather(perm, C0, p.ci, p.cj, Cp, cip, cjp)
        ps = _packets.packet_starts(starts)
        nb = int(ps[-1])
        pk0 = _packets.packet_scratch(nb)
        _packets.build(starts, _nlgs.group_phases(1, False), ps, np.arange(cip.shape[0]), Cp, cip, cjp, bodies, p.n,
                       pk0)
        fd = np.zeros((cip.shape[0], 4))

        def padded(V):
            V4 = np.zeros((V.shape[0], 4))
            _packets.pad_velocities(V, V4)
            return V4

        def fresh_packets(pk0=pk0):
            return _packets.Packets(*(a.copy() for a in pk0))

        C, V = Cp.copy(), V0.copy()
        scalar_sweeps(3, cip, cjp, C, V, p.rb, p.im, p.iI, fd, extrapolated)
        pk, Vq = fresh_packets(), padded(V0)
        packet_sweeps(3, nb, pk, Vq, extrapolated)
        rel = float(np.abs(Vq[:, :3] - V).max() / np.abs(V).max())
        if rel > 1e-10:
            raise SystemExit(f"the packet sweep differs from the scalar sweep: relative {rel:.2e}")
        times = {"scalar": [], "packets": []}
        for r in range(args.repeat + 1):
            for name in times:  # alternated, so that a slow minute hits both
                if name == "scalar":
                    C, V = Cp.copy(), V0.copy()
                    t0 = time.perf_counter()
                    scalar_sweeps(args.sweeps, cip, cjp, C, V, p.rb, p.im, p.iI, fd, extrapolated)
                else:
                    pk, Vq = fresh_packets(), padded(V0)
                    t0 = time.perf_counter()
                    packet_sweeps(args.sweeps, nb, pk, Vq, extrapolated)
                if r:
                    times[name].append(time.perf_counter() - t0)
        updates = args.sweeps * cip.shape[0]
        res = {"machine": f"{platform.processor() or platform.machine()}, 1 thread", "interleave": k,
               "stretches": int(_nlgs._stretches(cip.shape[0], k, p.solver.MIN_STRETCH)),
               "sweep": "extrapolated" if extrapolated else "plain", "contacts": int(cip.shape[0]),
               "packets": nb, "packets_lane_by_lane": int((pk0.real[:nb] > 0).sum()), "max_rel_diff_V": rel}
        for name, t in times.items():
            res[f"{name}_ns_per_update"] = round(1e9 * float(np.median(t)) / updates, 3)
            res[f"{name}_ns_best"] = round(1e9 * float(min(t)) / updates, 3)
        print(json.dumps(res))
        row_bytes = pk0.table[0].nbytes + pk0.i[0].nbytes + pk0.j[0].nbytes
        for sub in args.working_set:
            sub = min(sub, nb)
            sweeps = max(args.sweeps, round(args.sweeps * nb / sub))
            t = []
            for r in range(args.repeat + 1):
                pk, Vq = fresh_packets(), padded(V0)
                t0 = time.perf_counter()
                packet_sweeps(sweeps, sub, pk, Vq, extrapolated)
                if r:
                    t.append(time.perf_counter() - t0)
            updates = sweeps * sub * _packets.LANES
            print(json.dumps({"interleave": k, "packets": sub, "table_kB": round(sub * row_bytes / 1e3, 1),
                              "ns_per_update": round(1e9 * float(np.median(t)) / updates, 3),
                              "ns_best": round(1e9 * min(t) / updates, 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
