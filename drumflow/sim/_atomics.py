"""Atomic operations on int64 arrays inside numba kernels: LLVM's atomic instructions through numba
intrinsics, which numba does not offer itself.  For work handed between threads (a counter that gives
out groups, a flag that one thread takes): the sweep's phases shared out from both ends
(drumflow.sim._sweep_sums.group_of) and the prototypes of benchmarks/interface_claim.py and
benchmarks/claimed_domains.py."""

from __future__ import annotations

from numba import types
from numba.extending import intrinsic


@intrinsic
def fetch_add(typingctx, a, k, v):
    """a[k] += v atomically (sequentially consistent); returns the old a[k]."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", builder.gep(ary.data, [args[1]]), args[2], "seq_cst")
    return types.int64(a, types.intp, types.int64), codegen


@intrinsic
def load_acquire(typingctx, a, k):
    """a[k], read atomically (acquire)."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.load_atomic(builder.gep(ary.data, [args[1]]), "acquire", 8)
    return types.int64(a, types.intp), codegen


@intrinsic
def take(typingctx, a, k):
    """a[k] = 1 atomically; returns the old a[k] (0: the caller is the first to take it)."""
    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("xchg", builder.gep(ary.data, [args[1]]), one, "seq_cst")
    return types.int64(a, types.intp), codegen
