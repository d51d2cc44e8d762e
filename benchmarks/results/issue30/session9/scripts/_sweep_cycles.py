"""What the two scripts beside this one share: a cycle counter, the packet sweep of two domains timed per
thread, and the cached step cut into 2 domains with its packets."""
import numba
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from drumflow.sim import _packets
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


def two_domains(state):
    """(p, C0, V0, perm, starts, ps, pk, V4) of the cached step, 2 threads."""
    numba.set_num_threads(2)
    p, C0, V0 = warm_started(state)
    perm, starts = domain_split(p, 2)
    ps, pk, V4 = packets_of(p, C0, V0, perm, starts)
    return p, C0, V0, perm, starts, ps, pk, V4
