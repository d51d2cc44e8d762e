"""Per-thread cycles of the domain sweep, scalar (lanes 1) against packets (lanes 4), alternated, 2 threads."""
import json
import sys
import time

import numpy as np
from _sweep_cycles import packet_sweeps, rdtsc, two_domains  # this directory
from numba import njit, prange

from drumflow.sim import _nlgs


@njit(parallel=True)
def scalar_sweeps(n, starts, ci, cj, C, V, rb, im, iI, fd, cyc):
    for it in range(n):
        for k in prange(2):
            t0 = rdtsc()
            _nlgs._sweep_extrapolated(starts[k], starts[k + 1], False, ci, cj, C, V, rb, im, iI, 1.0, False, 0.0, fd)
            cyc[it, k] = rdtsc() - t0

p, C0, V0, perm, starts, ps, pk, V4 = two_domains(sys.argv[1])
nc = p.ci.shape[0]
Cp, cip, cjp = np.empty_like(C0), np.empty_like(p.ci), np.empty_like(p.cj)
_nlgs.gather(perm, C0, p.ci, p.cj, Cp, cip, cjp)
V = V0.copy()
fd = np.zeros((nc, 4))
n = 40
cyc = np.zeros((n, 2), np.int64)
packet_sweeps(2, ps, pk, V4, cyc)
scalar_sweeps(2, starts, cip, cjp, Cp, V, p.rb, p.im, p.iI, fd, cyc)
for r in range(5):
    for name in ("scalar", "packets"):
        t = time.perf_counter()
        if name == "packets":
            packet_sweeps(n, ps, pk, V4, cyc)
        else:
            scalar_sweeps(n, starts, cip, cjp, Cp, V, p.rb, p.im, p.iI, fd, cyc)
        wall = (time.perf_counter() - t) / n
        c = cyc[1:].astype(float)
        kcyc = [round(c[:, 0].mean() / 1e3, 1), round(c[:, 1].mean() / 1e3, 1)]
        print(json.dumps({"round": r, "sweep": name, "wall_us": round(wall * 1e6, 1), "thread_kcycles": kcyc,
                          "second_over_first": round(float(c[:, 1].mean() / c[:, 0].mean()), 3)}))
