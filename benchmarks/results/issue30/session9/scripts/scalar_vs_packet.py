"""Per-thread cycles of the domain sweep, scalar (lanes 1) against packets (lanes 4), alternated, 2 threads."""
import json
import sys
import time

import numba
import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from drumflow.sim import _nlgs, _packets
from drumflow.sim.step_problem import domain_split, packets_of, warm_started


@intrinsic
def rdtsc(typingctx):
    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen

@njit(parallel=True)
def packet_sweeps(n, ps, pk, V, cyc):
    for it in range(n):
        for k in prange(2):
            t0 = rdtsc()
            _packets._sweep_packets(ps[k], ps[k + 1], False, pk, V, 1.0, False, 0.0, True)
            cyc[it, k] = rdtsc() - t0

@njit(parallel=True)
def scalar_sweeps(n, starts, ci, cj, C, V, rb, im, iI, fd, cyc):
    for it in range(n):
        for k in prange(2):
            t0 = rdtsc()
            _nlgs._sweep_extrapolated(starts[k], starts[k + 1], False, ci, cj, C, V, rb, im, iI, 1.0, False, 0.0, fd)
            cyc[it, k] = rdtsc() - t0

numba.set_num_threads(2)
p, C0, V0 = warm_started(sys.argv[1])
perm, starts = domain_split(p, 2)
ps, pk, V4 = packets_of(p, C0, V0, perm, starts)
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
