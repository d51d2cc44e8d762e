"""Numba kernels: the NLGS sweep four contacts at a time, with SIMD arithmetic (``solver.lanes = 4``).

The interleaved sweep (``solver.interleave`` = K) takes each domain's contacts from K stretches of its
order in turn, so with K >= 4 four consecutive contacts of the sweep come from four stretches far
apart in the pile and almost never share a bead.  Such four form a *packet*: their local solves
(:func:`drumflow.sim._nlgs._local_solve`, the same contact law) read and write disjoint bodies, so
solving them at once is the same Gauss-Seidel sweep as solving them one after the other.  The packet's
arithmetic runs on <4 x double> vectors: numba does not vectorise the scalar sweep (each update reads
the bodies the last one wrote), so :func:`_make_packet_solve` writes the LLVM vector code itself.  A
packet whose contacts do share a bead (a few per thousand, where stretches meet; nearly all of a
group swept straight through), or that is short at the end of a group, is solved lane by lane in
order, in scalar code: the sweep stays the Gauss-Seidel sweep of the same order as ``lanes = 1``,
whatever the packets.

Results depend on the lanes only through rounding: the vector code neither fuses multiplications
into additions nor reorders sums as the scalar kernel's fast-math may, and sums its packets' terms
lane by lane, so a run with lanes = 4 follows the statistics of lanes = 1, not its bits (the
paired-packing test decides the default, docs/results/convergence.md 2c).  The clamps use LLVM's
maxnum / minnum, which turn a NaN impulse into 0 where the scalar code (and :func:`_lane_solve`) keeps
it; a NaN that comes from the positions or velocities leaves the beads' velocities NaN either way, and
the run's guard (positions, velocities) stops it.

Layout: a packet is one row of a (packets, COLS, 4) table, column k of its four lanes contiguous (one
vector load), with the bodies' constants copied in (they do not change within a step), so that only
the velocities are gathered and scattered.  The extrapolation's per-contact rows (f, D of
:mod:`._accelerate`) are columns of the same table.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic, overload

from ._accelerate import coefficient, step_beads, step_velocities
from ._detect import _U
from ._sweep_sums import (
    CRIT_VELOCITY,
    SERIAL,
    end_phase,
    group_of,
    phase_schedule,
    phase_tasks,
    put_sums,
    stopping_measure,
)

LANES = 4
# columns of the packet table (each holds LANES values): the contact table's (drumflow.sim._nlgs C)
# first, then the bodies' constants (r_i, r_j, 1/m_i, 1/m_j, r_i/I_i, r_j/I_j), then the
# extrapolation's f (this sweep's change) and D (the change between two sweeps' results)
(K_NX, K_NZ, K_WNN_INV, K_WTT_INV, K_MU, K_TARGET, K_WUT, K_PN, K_PT, K_RI, K_RJ, K_MI, K_MJ, K_RII, K_RIJ,
 K_FN, K_FT, K_DN, K_DT) = range(19)
N_COLS = 19
# columns of drumflow.sim._nlgs's contact table C, copied into the first nine (the same order)
_C_COLS = 9

#: The packets of a step: table (cap, N_COLS, LANES); i, j (cap, LANES) the lanes' bodies; first (cap,)
#: the sweep position of lane 0 (lane q is first + q); real (cap,) how many lanes hold a contact, 0 when
#: all four do and share no bead (solved as a vector; otherwise lane by lane).
Packets = namedtuple("Packets", ["table", "i", "j", "first", "real"])


@njit(cache=True)
def packet_scratch(cap):
    """:data:`Packets` for up to cap packets."""
    return Packets(table=np.zeros((cap, N_COLS, LANES)), i=np.zeros((cap, LANES), np.int64),
                   j=np.zeros((cap, LANES), np.int64), first=np.zeros(cap, np.int64), real=np.zeros(cap, np.int64))


@njit(cache=True)
def packet_starts(starts):
    """The packets of each group of the sweep (contacts starts[g]..starts[g+1]-1, a group's last packet
    possibly short): packets ps[g]..ps[g+1]-1."""
    ng = starts.shape[0] - 1
    ps = np.zeros(ng + 1, np.int64)
    for g in range(ng):
        ps[g + 1] = ps[g] + (starts[g + 1] - starts[g] + LANES - 1) // LANES
    return ps


@njit(cache=True, inline="always")
def _build_one(b, lo, hi, a0, perm, C, ci, cj, rb, im, iI, n, table, pi, pj, first, real):
    """Packet b: sweep positions a0..a0+3 of the group lo..hi-1 (fewer at its end)."""
    first[b] = a0
    count = min(LANES, hi - a0)
    for q in range(LANES):
        if q < count:
            c = _U(perm[a0 + q])
            i = _U(ci[c])
            j = _U(cj[c])
            for k in range(_C_COLS):
                table[b, k, q] = C[c, k]
            table[b, K_RI, q] = rb[i]
            table[b, K_RJ, q] = rb[j]
            table[b, K_MI, q] = im[i]
            table[b, K_MJ, q] = im[j]
            table[b, K_RII, q] = rb[i] * iI[i]
            table[b, K_RIJ, q] = rb[j] * iI[j]
            pi[b, q] = i
            pj[b, q] = j
        else:
            for k in range(N_COLS):
                table[b, k, q] = 0.0
            pi[b, q] = pi[b, 0]
            pj[b, q] = pj[b, 0]
        table[b, K_FN, q] = 0.0
        table[b, K_FT, q] = 0.0
        table[b, K_DN, q] = 0.0
        table[b, K_DT, q] = 0.0
    shared = count < LANES
    for q in range(count):
        for r in range(q + 1, count):
            i, j = pi[b, q], pj[b, q]
            i2, j2 = pi[b, r], pj[b, r]
            if i == i2 or (i == j2 and j2 < n) or (j < n and (j == i2 or j == j2)):
                shared = True
    real[b] = count if shared else 0


@njit(cache=True, parallel=True)
def build(starts, phases, ps, perm, C, ci, cj, bodies, n, pk):
    """Fill the packets pk (:data:`Packets`) of the sweep order perm (sweep position a is contact
    perm[a] of the list-ordered table C, ci, cj), grouped at starts in the phases of
    drumflow.sim._nlgs.group_phases, packets ps (:func:`packet_starts`); n beads (rows n.. are walls,
    never changed by a sweep).

    Each domain's packets are filled in one task of a parallel loop over the domains, as the sweeps
    (:func:`nlgs_packets`) run them: with the OpenMP layer's static schedule (the one drumflow runs,
    drumflow/_threading_layer.py) a domain goes to the same thread in both loops, which then finds
    its packets in its own cache (filled by the other core, a table of a few MB would cross between
    the cores every step).  The packets are the same whichever thread fills them.
    The interface's groups, swept after the domains, and a single domain's are filled in parallel
    (one group: over its packets; more: over the groups)."""
    rb, im, iI = bodies.rb, bodies.im, bodies.iI
    table, pi, pj, first, real = pk.table, pk.i, pk.j, pk.first, pk.real
    n_dom = phases[1]
    n_groups = phases[-1]
    if n_groups != starts.shape[0] - 1:
        raise ValueError("build: phases must end at the number of groups in starts")
    by_domain = n_dom if n_dom > 1 else 0  # one domain is swept by one thread: its packets filled in parallel
    for g in prange(by_domain):
        _build_group(g, starts, ps, perm, C, ci, cj, rb, im, iI, n, table, pi, pj, first, real)
    if n_groups - by_domain > 1 and by_domain > 0:
        for g in prange(by_domain, n_groups):
            _build_group(g, starts, ps, perm, C, ci, cj, rb, im, iI, n, table, pi, pj, first, real)
    else:
        for g in range(by_domain, n_groups):
            lo, hi = starts[g], starts[g + 1]
            for b in prange(ps[g], ps[g + 1]):
                _build_one(b, lo, hi, lo + (b - ps[g]) * LANES, perm, C, ci, cj, rb, im, iI, n, table, pi, pj,
                           first, real)


@njit(cache=True, inline="always")
def _build_group(g, starts, ps, perm, C, ci, cj, rb, im, iI, n, table, pi, pj, first, real):
    lo, hi = starts[g], starts[g + 1]
    for b in range(ps[g], ps[g + 1]):
        _build_one(b, lo, hi, lo + (b - ps[g]) * LANES, perm, C, ci, cj, rb, im, iI, n, table, pi, pj, first, real)


@njit(cache=True, parallel=True)
def pad_velocities(V, V4):
    """The velocities V (nb, 3) into the first three columns of V4 (at least nb rows, 4 columns): the
    packet sweeps read and write a body's row as one vector."""
    for i in prange(V.shape[0]):
        for q in range(3):
            V4[i, q] = V[i, q]
        V4[i, 3] = 0.0


@njit(cache=True, parallel=True)
def unpad_velocities(V4, V):
    """:func:`pad_velocities` undone: V (nb, 3) from V4."""
    for i in prange(V.shape[0]):
        for q in range(3):
            V[i, q] = V4[i, q]


@njit(cache=True, parallel=True)
def put_back(ps_end, pk, perm, C):
    """The packets' impulses back into the list-ordered table C (columns P_n, P_t of contact
    perm[a] for sweep position a)."""
    table, first, real = pk.table, pk.first, pk.real
    for b in prange(ps_end):
        count = LANES if real[b] == 0 else real[b]
        for q in range(count):
            c = _U(perm[first[b] + q])
            C[c, K_PN] = table[b, K_PN, q]
            C[c, K_PT] = table[b, K_PT, q]


# ---- the vector solve of one packet (LLVM <4 x double>) ----

_F64 = ir.DoubleType()
_VEC = ir.VectorType(_F64, LANES)
_I64 = ir.IntType(64)


def _vector_fn(builder, name):
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VEC, [_VEC, _VEC]), name)


def _make_packet_solve(extrapolated: bool, velocity: bool):
    """The intrinsic solving packet b of the table at once, (P, b, ii, jj, V, relax, gamma, acc): adds
    to row k of acc (5, LANES) each lane's term of the sums of drumflow.sim._nlgs._sweep_extrapolated
    (|dP|^2, |P|^2, |du|^2 (with velocity), and when extrapolated (f - f_before) . f and
    |f - f_before|^2; gamma is used only then)."""

    @intrinsic
    def packet_solve(typingctx, P, b, ii, jj, V, relax, gamma, acc):
        # the code below reads the arrays' memory by hand: refuse any other layout at typing time
        arrays = ((P, 3, types.float64), (ii, 2, types.int64), (jj, 2, types.int64), (V, 2, types.float64),
                  (acc, 2, types.float64))
        if not all(isinstance(a, types.Array) and a.ndim == nd and a.layout == "C" and a.dtype == dt
                   for a, nd, dt in arrays):
            raise TypingError("packet_solve: P (float64, 3-D), ii, jj (int64, 2-D), V, acc (float64, 2-D), "
                              "all C-contiguous")
        if not (isinstance(b, types.Integer) and relax == types.float64 and gamma == types.float64):
            raise TypingError("packet_solve: b an integer, relax and gamma float64")
        sig = types.void(P, b, ii, jj, V, relax, gamma, acc)

        def codegen(context, builder, signature, args):
            aP, ab, aii, ajj, aV, arelax, agamma, aacc = args
            ty = signature.args
            pP = context.make_array(ty[0])(context, builder, aP).data
            pii = context.make_array(ty[2])(context, builder, aii).data
            pjj = context.make_array(ty[3])(context, builder, ajj).data
            pV = context.make_array(ty[4])(context, builder, aV).data
            pacc = context.make_array(ty[7])(context, builder, aacc).data
            bb = builder.sext(ab, _I64) if ab.type.width < 64 else ab
            base = builder.gep(pP, [builder.mul(bb, _I64(N_COLS * LANES))])
            vptr = _VEC.as_pointer()

            def col(k, at=base):
                return builder.bitcast(builder.gep(at, [_I64(k * LANES)]), vptr)

            def load(k):
                return builder.load(col(k), align=8)

            def store(k, v):
                builder.store(v, col(k), align=8)

            def splat(x):
                v = ir.Constant(_VEC, ir.Undefined)
                for q in range(LANES):
                    v = builder.insert_element(v, x, _I64(q))
                return v

            lane_i = builder.gep(pii, [builder.mul(bb, _I64(LANES))])
            lane_j = builder.gep(pjj, [builder.mul(bb, _I64(LANES))])

            def rows_of(lanes):  # each lane's body row of V (4 doubles: v_x, v_z, w, unused)
                return [builder.gep(pV, [builder.shl(builder.load(builder.gep(lanes, [_I64(q)])), _I64(2))])
                        for q in range(LANES)]

            ptr_i, ptr_j = rows_of(lane_i), rows_of(lane_j)

            def gather(ptrs):
                """(v_x, v_z, w) of the four rows as three vectors."""
                out = []
                for k in range(3):
                    v = ir.Constant(_VEC, ir.Undefined)
                    for q in range(LANES):
                        v = builder.insert_element(v, builder.load(builder.gep(ptrs[q], [_I64(k)])), _I64(q))
                    out.append(v)
                return out

            def scatter(ptrs, v):
                for q in range(LANES):
                    for k in range(3):
                        builder.store(builder.extract_element(v[k], _I64(q)), builder.gep(ptrs[q], [_I64(k)]))

            sub, mul, add = builder.fsub, builder.fmul, builder.fadd
            vmax, vmin = _vector_fn(builder, "llvm.maxnum.v4f64"), _vector_fn(builder, "llvm.minnum.v4f64")
            zero = ir.Constant(_VEC, [ir.Constant(_F64, 0.0)] * LANES)
            vi = gather(ptr_i)
            vj = gather(ptr_j)
            nx, nz = load(K_NX), load(K_NZ)
            wnn, wtt = load(K_WNN_INV), load(K_WTT_INV)
            relax_v = splat(arelax)
            gn, gt = load(K_PN), load(K_PT)
            if extrapolated:
                gamma_v = splat(agamma)
                pn_old = sub(gn, mul(gamma_v, load(K_DN)))
                pt_old = sub(gt, mul(gamma_v, load(K_DT)))
            else:
                pn_old, pt_old = gn, gt
            # the local solve of drumflow.sim._nlgs._local_solve_from, lane by lane
            dvx = sub(vi[0], vj[0])
            dvz = sub(vi[1], vj[1])
            un = add(mul(dvx, nx), mul(dvz, nz))
            ut = sub(sub(sub(add(sub(zero, mul(dvx, nz)), mul(dvz, nx)), mul(load(K_RI), vi[2])),
                         mul(load(K_RJ), vj[2])), load(K_WUT))
            pn = builder.call(vmax, [sub(pn_old, mul(mul(relax_v, sub(un, load(K_TARGET))), wnn)), zero])
            lim = mul(load(K_MU), pn)
            pt = builder.call(vmin, [builder.call(vmax, [sub(pt_old, mul(mul(relax_v, ut), wtt)), sub(zero, lim)]),
                                     lim])
            dpn = sub(pn, pn_old)
            dpt = sub(pt, pt_old)
            px = sub(mul(dpn, nx), mul(dpt, nz))
            pz = add(mul(dpn, nz), mul(dpt, nx))
            mi, mj = load(K_MI), load(K_MJ)
            new_i = [add(vi[0], mul(mi, px)), add(vi[1], mul(mi, pz)), sub(vi[2], mul(load(K_RII), dpt))]
            new_j = [sub(vj[0], mul(mj, px)), sub(vj[1], mul(mj, pz)), sub(vj[2], mul(load(K_RIJ), dpt))]
            scatter(ptr_i, new_i)  # lanes share only walls, whose rows they write back unchanged
            scatter(ptr_j, new_j)
            store(K_PN, pn)
            store(K_PT, pt)
            terms = {0: add(mul(dpn, dpn), mul(dpt, dpt)), 1: add(mul(pn, pn), mul(pt, pt))}
            if velocity:
                dun = builder.fdiv(dpn, wnn)
                dut = builder.fdiv(dpt, wtt)
                terms[2] = add(mul(dun, dun), mul(dut, dut))
            if extrapolated:
                en = sub(dpn, load(K_FN))
                et = sub(dpt, load(K_FT))
                terms[3] = add(mul(en, dpn), mul(et, dpt))
                terms[4] = add(mul(en, en), mul(et, et))
                store(K_FN, dpn)
                store(K_FT, dpt)
                store(K_DN, sub(pn, gn))
                store(K_DT, sub(pt, gt))
            for k, v in terms.items():
                ptr = col(k, pacc)
                builder.store(add(builder.load(ptr, align=8), v), ptr, align=8)
            return context.get_dummy_value()

        return sig, codegen

    return packet_solve


_solve_plain = _make_packet_solve(False, False)
_solve_plain_velocity = _make_packet_solve(False, True)
_solve_extrapolated = _make_packet_solve(True, False)
_solve_extrapolated_velocity = _make_packet_solve(True, True)


@intrinsic
def _prefetch_row(typingctx, V, i):
    """Ask for the start of row i of V in this core's cache, to be written (prefetchw; a row of the
    padded velocities, 4 doubles, is one cache line or half of one): it does not wait for the line,
    and changes nothing."""
    if not (isinstance(V, types.Array) and V.ndim == 2 and V.layout == "C" and V.dtype == types.float64
            and isinstance(i, types.Integer)):
        raise TypingError("_prefetch_row: V (float64, 2-D, C-contiguous) and an integer row")

    signed = i.signed

    def codegen(context, builder, signature, args):
        aV, ai = args
        ary = context.make_array(signature.args[0])(context, builder, aV)
        row = ai if ai.type.width == 64 else (builder.sext(ai, _I64) if signed else builder.zext(ai, _I64))
        i8p = ir.IntType(8).as_pointer()
        stride = cgutils.unpack_tuple(builder, ary.strides, 2)[0]  # bytes per row
        ptr = builder.gep(builder.bitcast(ary.data, i8p), [builder.mul(row, stride)])
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0i8")
        builder.call(fn, [ptr, i32(1), i32(3), i32(1)])  # write, keep close, data
        return context.get_dummy_value()

    return types.void(V, i), codegen


@njit(cache=True, inline="always")
def _prefetch_bodies(lo, hi, pk, V):
    """Prefetch the velocity rows of packets lo..hi-1's bodies.  The interface's sweep, run by one
    thread after the domains', reads the rows of the other domain's beads at the interface, which
    the other core has just written: asked for all at once, their transfers overlap instead of
    coming one after the other along the sweep (each update waits for the last)."""
    ii, jj = pk.i, pk.j
    for b in range(lo, hi):
        for q in range(LANES):
            _prefetch_row(V, ii[b, q])
            _prefetch_row(V, jj[b, q])


@njit(cache=True, inline="always")
def _lane_solve(P, b, q, ii, jj, V, relax, gamma, extrapolated):
    """Lane q of packet b solved alone, in scalar code (the packet's lanes share a bead or some are
    empty); the same arithmetic as the vector solve, but for a NaN impulse, which its max / min keep
    as the scalar kernels do.  Returns (dPn, dPt, Pn, Pt, sa, sb)."""
    i = ii[b, q]
    j = jj[b, q]
    gn = P[b, K_PN, q]
    gt = P[b, K_PT, q]
    pn_old = gn - gamma * P[b, K_DN, q] if extrapolated else gn
    pt_old = gt - gamma * P[b, K_DT, q] if extrapolated else gt
    nx = P[b, K_NX, q]
    nz = P[b, K_NZ, q]
    dvx = V[i, 0] - V[j, 0]
    dvz = V[i, 1] - V[j, 1]
    un = dvx * nx + dvz * nz
    ut = -dvx * nz + dvz * nx - P[b, K_RI, q] * V[i, 2] - P[b, K_RJ, q] * V[j, 2] - P[b, K_WUT, q]
    pn = max(pn_old - relax * (un - P[b, K_TARGET, q]) * P[b, K_WNN_INV, q], 0.0)
    lim = P[b, K_MU, q] * pn
    pt = min(max(pt_old - relax * ut * P[b, K_WTT_INV, q], -lim), lim)
    dpn = pn - pn_old
    dpt = pt - pt_old
    px = dpn * nx - dpt * nz
    pz = dpn * nz + dpt * nx
    V[i, 0] += P[b, K_MI, q] * px
    V[i, 1] += P[b, K_MI, q] * pz
    V[i, 2] -= P[b, K_RII, q] * dpt
    V[j, 0] -= P[b, K_MJ, q] * px
    V[j, 1] -= P[b, K_MJ, q] * pz
    V[j, 2] -= P[b, K_RIJ, q] * dpt
    P[b, K_PN, q] = pn
    P[b, K_PT, q] = pt
    sa = 0.0
    sb = 0.0
    if extrapolated:
        en = dpn - P[b, K_FN, q]
        et = dpt - P[b, K_FT, q]
        sa = en * dpn + et * dpt
        sb = en * en + et * et
        P[b, K_FN, q] = dpn
        P[b, K_FT, q] = dpt
        P[b, K_DN, q] = pn - gn
        P[b, K_DT, q] = pt - gt
    return dpn, dpt, pn, pt, sa, sb


@njit(cache=True, inline="always")
def _sweep_body(lo, hi, backward, pk, V, relax, gamma, extrapolated, velocity):
    """:func:`_sweep_packets` for constant extrapolated and velocity (inlined: the branches on them fold)."""
    P, ii, jj, real = pk.table, pk.i, pk.j, pk.real
    acc = np.zeros((5, LANES))  # the vector packets' sums, lane by lane
    num = 0.0
    den = 0.0
    dv = 0.0
    sa = 0.0
    sb = 0.0
    for a in range(hi - lo):
        b = _U(hi - 1 - a) if backward else _U(lo + a)
        count = real[b]
        if count == 0:
            if extrapolated:
                if velocity:
                    _solve_extrapolated_velocity(P, b, ii, jj, V, relax, gamma, acc)
                else:
                    _solve_extrapolated(P, b, ii, jj, V, relax, gamma, acc)
            else:
                if velocity:
                    _solve_plain_velocity(P, b, ii, jj, V, relax, gamma, acc)
                else:
                    _solve_plain(P, b, ii, jj, V, relax, gamma, acc)
        else:
            for r in range(count):
                q = count - 1 - r if backward else r
                dpn, dpt, pn, pt, ea, eb = _lane_solve(P, b, q, ii, jj, V, relax, gamma, extrapolated)
                num += dpn * dpn + dpt * dpt
                den += pn * pn + pt * pt
                sa += ea
                sb += eb
                if velocity:
                    dun = dpn / P[b, K_WNN_INV, q]
                    dut = dpt / P[b, K_WTT_INV, q]
                    dv += dun * dun + dut * dut
    for q in range(LANES):  # in a fixed order
        num += acc[0, q]
        den += acc[1, q]
        dv += acc[2, q]
        sa += acc[3, q]
        sb += acc[4, q]
    return num, den, dv, sa, sb


@njit(cache=True)
def _sweep_plain(lo, hi, backward, pk, V, relax):
    return _sweep_body(lo, hi, backward, pk, V, relax, 0.0, False, False)


@njit(cache=True)
def _sweep_plain_velocity(lo, hi, backward, pk, V, relax):
    return _sweep_body(lo, hi, backward, pk, V, relax, 0.0, False, True)


@njit(cache=True)
def _sweep_extrapolated(lo, hi, backward, pk, V, relax, gamma):
    return _sweep_body(lo, hi, backward, pk, V, relax, gamma, True, False)


@njit(cache=True)
def _sweep_extrapolated_velocity(lo, hi, backward, pk, V, relax, gamma):
    return _sweep_body(lo, hi, backward, pk, V, relax, gamma, True, True)


@njit(cache=True, inline="always")
def _sweep_packets(lo, hi, backward, pk, V, relax, velocity, gamma, extrapolated):
    """One Gauss-Seidel pass over packets lo..hi-1 (backwards, lanes too, if ``backward``); returns
    (sum |dP|^2, sum |P|^2, sum |du|^2, sa, sb) as drumflow.sim._nlgs._sweep_extrapolated (the vector
    packets' terms summed lane by lane over the pass, then added in lane order)."""
    if extrapolated:
        if velocity:
            return _sweep_extrapolated_velocity(lo, hi, backward, pk, V, relax, gamma)
        return _sweep_extrapolated(lo, hi, backward, pk, V, relax, gamma)
    if velocity:
        return _sweep_plain_velocity(lo, hi, backward, pk, V, relax)
    return _sweep_plain(lo, hi, backward, pk, V, relax)


@njit(cache=True, parallel=True)
def _nlgs_packets_plain(ps, phases, nc, pk, bodies, rule):
    """:func:`nlgs_packets` with the plain sweeps."""
    V = bodies.V
    tol, max_it, relax = rule.tol, rule.max_it, rule.relax
    symmetric, v_ref = rule.symmetric, rule.v_ref
    velocity = rule.criterion == CRIT_VELOCITY
    n_groups = phases[-1]
    n_phases = phases.shape[0] - 1
    part = np.zeros((n_groups, 5))
    flags = np.zeros(8 * n_groups, np.int64)
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        for s in range(n_phases):
            f = n_phases - 1 - s if backward else s
            g0, g1 = phases[f], phases[f + 1]
            how = phase_schedule(f, g1 - g0, rule.two_ended)
            if how == SERIAL:  # one group (or none) on this thread
                for g in range(g0, g1):
                    if not backward:
                        _prefetch_bodies(ps[g], ps[g + 1], pk, V)
                    put_sums(part, g, _sweep_packets(ps[g], ps[g + 1], backward, pk, V, relax, velocity, 0.0, False))
                continue
            tasks, turns = phase_tasks(how, g1 - g0)
            for t in prange(tasks):
                for a in range(turns):
                    g = group_of(how, t, a, g0, g1, flags)
                    if g < 0:
                        break
                    put_sums(part, g, _sweep_packets(ps[g], ps[g + 1], backward, pk, V, relax, velocity, 0.0, False))
            end_phase(how, g0, g1, flags)
        num = 0.0
        den = 0.0
        dv = 0.0
        for g in range(n_groups):  # in a fixed order: the sums do not depend on the thread count
            num += part[g, 0]
            den += part[g, 1]
            dv += part[g, 2]
        err = stopping_measure(num, den, dv, nc, rule.criterion, v_ref)
        if err < tol:
            break
    return it, err


@njit(cache=True, parallel=True)
def _nlgs_packets_extrapolated(ps, phases, nc, pk, bodies, rule, ext):
    """:func:`nlgs_packets` with the extrapolation between sweeps (drumflow.sim._nlgs's
    _nlgs_domains_extrapolated, the f and D rows in the packets; the phases handed out as it hands
    them out)."""
    V = bodies.V
    tol, max_it, relax, gamma_max = rule.tol, rule.max_it, rule.relax, rule.gamma_max
    symmetric, v_ref = rule.symmetric, rule.v_ref
    velocity = rule.criterion == CRIT_VELOCITY
    n_dom = phases[1]
    n_groups = phases[-1]
    n_phases = phases.shape[0] - 1
    vg, beads, bead_starts = ext.vg, ext.beads, ext.bead_starts
    grouped = bead_starts.shape[0] == n_dom + 1
    part = np.zeros((n_groups, 5))
    total = np.zeros(5)
    flags = np.zeros(8 * n_groups, np.int64)
    for i in prange(V.shape[0]):
        for q in range(3):
            vg[i, q] = V[i, q]
    gamma = 0.0
    err = 0.0
    it = 0
    for it in range(1, max_it + 1):
        backward = symmetric != 0 and it % 2 == 0
        by_domain = it > 1 and grouped and not backward
        if it > 1 and not by_domain:
            step_velocities(V, ext, gamma)
        for s in range(n_phases):
            f = n_phases - 1 - s if backward else s
            g0, g1 = phases[f], phases[f + 1]
            how = phase_schedule(f, g1 - g0, rule.two_ended)
            if how == SERIAL:
                for g in range(g0, g1):
                    if not backward:
                        _prefetch_bodies(ps[g], ps[g + 1], pk, V)
                    put_sums(part, g, _sweep_packets(ps[g], ps[g + 1], backward, pk, V, relax, velocity, gamma, True))
                continue
            tasks, turns = phase_tasks(how, g1 - g0)
            for t in prange(tasks):
                for a in range(turns):
                    g = group_of(how, t, a, g0, g1, flags)
                    if g < 0:
                        break
                    if by_domain and g < n_dom:
                        step_beads(V, vg, beads, bead_starts[g], bead_starts[g + 1], gamma)
                    put_sums(part, g, _sweep_packets(ps[g], ps[g + 1], backward, pk, V, relax, velocity, gamma, True))
            end_phase(how, g0, g1, flags)
        total[:] = 0.0
        for g in range(n_groups):
            for q in range(5):
                total[q] += part[g, q]
        gamma = coefficient(total[3], total[4], gamma_max) if it > 1 else 0.0
        err = stopping_measure(total[0], total[1], total[2], nc, rule.criterion, v_ref)
        if err < tol:
            break
    return it, err


def _packets_of(ps, phases, nc, pk, bodies, rule, ext):
    """The sweeps of :func:`nlgs_packets` for ext's type (in compiled code only)."""


@overload(_packets_of)
def _packets_of_type(ps, phases, nc, pk, bodies, rule, ext):
    # chosen by the type of ext as numba compiles the caller (drumflow.sim._nlgs._serial_of)
    if isinstance(ext, types.NoneType):
        return lambda ps, phases, nc, pk, bodies, rule, ext: _nlgs_packets_plain(ps, phases, nc, pk, bodies, rule)
    return lambda ps, phases, nc, pk, bodies, rule, ext: _nlgs_packets_extrapolated(ps, phases, nc, pk, bodies, rule,
                                                                                     ext)


@njit(cache=True)
def nlgs_packets(ps, phases, nc, pk, bodies, rule, ext):
    """NLGS over the packets pk of nc contacts grouped as drumflow.sim._nlgs.nlgs_domains groups its
    contacts: group g is packets ps[g]..ps[g+1]-1, the groups of a phase (phases, as
    drumflow.sim._nlgs.group_phases gives them: the domains, then the interface or its colours)
    share no bead and are swept in parallel, the phases in turn.  The same sweeps and
    stopping rule as nlgs_domains (rule: a SweepRule; ext: None, the plain sweeps, or the
    extrapolation's work arrays, whose vg, beads and bead_starts it uses).  bodies.V must be the
    velocities padded to 4 columns (:func:`pad_velocities`).  Returns (sweeps, norm)."""
    if bodies.V.shape[1] != 4:
        raise ValueError("nlgs_packets: the velocities must be padded to 4 columns")
    if phases[-1] != ps.shape[0] - 1:
        raise ValueError("nlgs_packets: phases must end at the number of groups in ps")
    return _packets_of(ps, phases, nc, pk, bodies, rule, ext)
