"""Time an accelerated projected Jacobi iteration (APGD) against the Gauss-Seidel sweep, per contact.

studies/apgd_study.py counts the iterations the accelerated projected gradient needs for the sweeps'
error on one step (about 1.5 times the extrapolated sweeps on the paper drum).  This script answers
the other half: what one iteration costs, written as the solver would write it in numba, next to
the solver's own sweeps on the same step.  An iteration is two passes, each free of dependencies
between its updates (parallel over contacts, then over beads, no domains and no colouring):

    contacts: P' = proj(Y - rho D^-1 (u(Y) - target)),  Y' = P' + beta (P' - P),
              and the impulse change Y' - P0 as a vector (x, z) and a torque term, per contact;
    beads:    V(Y') = V0 + M^-1 (the sum over the bead's contacts of those changes).

The kernel here is a prototype for timing, not the solver's: it checks its own result against the
numpy iteration of drumflow.sim.step_problem.ContactProblem on the same step before timing.  Prints one JSON line per
kernel and thread count: ns per contact per iteration (median and best of --repeat calls).  Run it
on an otherwise idle machine:

    NUMBA_THREADING_LAYER=omp python benchmarks/jacobi_kernel.py benchmarks/.cache/flow_7183_*.npz
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from numba import njit, prange


@njit(fastmath=True, inline="always")
def _contact_update(c, ci, cj, C, P, Y, Vy, P0, rb, rho, beta, imp):
    """Contact c's projected step from the velocities Vy of the impulses Y, its momentum, and its
    impulse change as a vector (imp); returns |P' - Y|^2."""
    i = ci[c]
    j = cj[c]
    nx = C[c, 0]
    nz = C[c, 1]
    dvx = Vy[i, 0] - Vy[j, 0]
    dvz = Vy[i, 1] - Vy[j, 1]
    un = dvx * nx + dvz * nz
    ut = -dvx * nz + dvz * nx - rb[i] * Vy[i, 2] - rb[j] * Vy[j, 2] - C[c, 6]
    yn = Y[c, 0]
    yt = Y[c, 1]
    pn = yn - rho * (un - C[c, 5]) * C[c, 2]
    if pn < 0.0:
        pn = 0.0
    lim = C[c, 4] * pn
    pt = min(max(yt - rho * ut * C[c, 3], -lim), lim)
    qn = pn + beta * (pn - P[c, 0])
    qt = pt + beta * (pt - P[c, 1])
    P[c, 0] = pn
    P[c, 1] = pt
    Y[c, 0] = qn
    Y[c, 1] = qt
    dn = qn - P0[c, 0]
    dt = qt - P0[c, 1]
    imp[c, 0] = dn * nx - dt * nz
    imp[c, 1] = dn * nz + dt * nx
    imp[c, 2] = dt
    return (pn - yn) * (pn - yn) + (pt - yt) * (pt - yt)


@njit(fastmath=True, inline="always")
def _bead_velocity(b, Vy, V0, rb, im, iI, istart, jstart, jorder, imp):
    """Bead b's velocity from the impulse changes of its contacts (as i, then as j)."""
    sx = 0.0
    sz = 0.0
    st = 0.0
    for c in range(istart[b], istart[b + 1]):
        sx += imp[c, 0]
        sz += imp[c, 1]
        st += imp[c, 2]
    for a in range(jstart[b], jstart[b + 1]):
        c = jorder[a]
        sx -= imp[c, 0]
        sz -= imp[c, 1]
        st += imp[c, 2]
    Vy[b, 0] = V0[b, 0] + im[b] * sx
    Vy[b, 1] = V0[b, 1] + im[b] * sz
    Vy[b, 2] = V0[b, 2] - rb[b] * iI[b] * st


@njit(parallel=True, fastmath=True)
def _apgd_iterations(n_it, ci, cj, C, P, Y, Vy, V0, P0, rb, im, iI, istart, jstart, jorder, rho, imp, t):
    """n_it iterations of the accelerated projected Jacobi from (P, Y, Vy = V(Y)), in place; returns
    Nesterov's t after them and the last iteration's sum |P' - Y|^2 (the residual)."""
    nc = ci.shape[0]
    n = istart.shape[0] - 1
    res = 0.0
    for _ in range(n_it):
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_new
        res = 0.0
        for c in prange(nc):
            res += _contact_update(c, ci, cj, C, P, Y, Vy, P0, rb, rho, beta, imp)
        for b in prange(n):
            _bead_velocity(b, Vy, V0, rb, im, iI, istart, jstart, jorder, imp)
        t = t_new
    return t, res


@njit(parallel=True, fastmath=True)
def _contact_passes(n_it, ci, cj, C, P, Y, Vy, P0, rb, rho, imp):
    """The contact pass alone, n_it times (to time it)."""
    res = 0.0
    for _ in range(n_it):
        for c in prange(ci.shape[0]):
            res += _contact_update(c, ci, cj, C, P, Y, Vy, P0, rb, rho, 0.5, imp)
    return res


@njit(parallel=True, fastmath=True)
def _bead_passes(n_it, Vy, V0, rb, im, iI, istart, jstart, jorder, imp):
    """The bead pass alone, n_it times (to time it)."""
    for _ in range(n_it):
        for b in prange(istart.shape[0] - 1):
            _bead_velocity(b, Vy, V0, rb, im, iI, istart, jstart, jorder, imp)


def _numpy_apgd(prob, rho, n_it):
    """The same iterations with numpy (drumflow.sim.step_problem.ContactProblem; no restart)."""
    P = prob.P0.copy()
    Y = P.copy()
    t = 1.0
    for _ in range(n_it):
        P_new = prob.projected_step(Y, rho)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        Y = P_new + ((t - 1.0) / t_new) * (P_new - P)
        P, t = P_new, t_new
    return P


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--iterations", type=int, default=60, help="iterations per call")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)

    import numba

    from drumflow.sim.step_problem import ContactProblem, one_step_problem, serial_sweeps

    ci, cj, C0, V0, rb, im, iI, d = one_step_problem(args.state)
    n = V0.shape[0] - 1
    while n > 0 and im[n - 1] == 0.0:  # the bead rows: walls (1/m = 0) come after them
        n -= 1
    nc = ci.shape[0]
    ci64, cj64 = ci.astype(np.int64), cj.astype(np.int64)
    if np.any(np.diff(ci64) < 0):
        raise SystemExit("the contact list is not sorted by its first bead")
    istart = np.searchsorted(ci64, np.arange(n + 1)).astype(np.int64)
    bead_j = cj64 < n
    jorder = np.nonzero(bead_j)[0][np.argsort(cj64[bead_j], kind="stable")].astype(np.int64)
    jstart = np.searchsorted(cj64[jorder], np.arange(n + 1)).astype(np.int64)
    prob = ContactProblem(ci, cj, C0, V0, rb, im, iI)
    rho = 1.5 / prob.lambda_max()
    P0 = prob.P0.copy()

    def fresh():
        return P0.copy(), P0.copy(), V0.copy(), np.empty((nc, 3))

    # the kernel against the numpy iteration
    P, Y, Vy, imp = fresh()
    _apgd_iterations(40, ci64, cj64, C0, P, Y, Vy, V0, P0, rb, im, iI, istart, jstart, jorder, rho, imp, 1.0)
    P_np = _numpy_apgd(prob, rho, 40)
    rel = float(np.linalg.norm(P - P_np) / np.linalg.norm(P_np))
    if rel > 1e-9:
        raise SystemExit(f"the kernel differs from the numpy iteration: relative {rel:.2e}")

    machine = f"{platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} cores"
    for threads in args.threads:
        numba.set_num_threads(threads)
        t = []
        for r in range(args.repeat + 1):
            P, Y, Vy, imp = fresh()
            t0 = time.perf_counter()
            _apgd_iterations(
                args.iterations, ci64, cj64, C0, P, Y, Vy, V0, P0, rb, im, iI, istart, jstart, jorder, rho, imp, 1.0
            )
            if r:
                t.append(time.perf_counter() - t0)
        passes = {}
        for name in ("contacts", "beads"):
            tp = []
            for r in range(args.repeat + 1):
                P, Y, Vy, imp = fresh()
                t0 = time.perf_counter()
                if name == "contacts":
                    _contact_passes(args.iterations, ci64, cj64, C0, P, Y, Vy, P0, rb, rho, imp)
                else:
                    _bead_passes(args.iterations, Vy, V0, rb, im, iI, istart, jstart, jorder, imp)
                if r:
                    tp.append(time.perf_counter() - t0)
            passes[name] = round(1e9 * float(np.median(tp)) / (args.iterations * nc), 3)
        per = args.iterations * nc
        print(
            json.dumps(
                {
                    "machine": machine,
                    "kernel": "apgd",
                    "ns_per_contact_of_each_pass_alone": passes,
                    "threads": threads,
                    "contacts": nc,
                    "iterations": args.iterations,
                    "check_against_numpy": rel,
                    "ns_per_contact_iteration_median": round(1e9 * float(np.median(t)) / per, 3),
                    "ns_per_contact_iteration_best": round(1e9 * float(min(t)) / per, 3),
                }
            )
        )
    numba.set_num_threads(1)
    for accelerate in (False, True):
        t = []
        for r in range(args.repeat + 1):
            C, V = C0.copy(), V0.copy()
            t0 = time.perf_counter()
            serial_sweeps(ci, cj, C, V, rb, im, iI, 0.0, 40, accelerate=accelerate)
            if r:
                t.append(time.perf_counter() - t0)
        per = 40 * nc
        print(
            json.dumps(
                {
                    "machine": machine,
                    "kernel": "gauss-seidel " + ("extrapolated" if accelerate else "plain"),
                    "threads": 1,
                    "contacts": nc,
                    "sweeps": 40,
                    "note": "_nlgs.nlgs_serial in list order",
                    "ns_per_contact_iteration_median": round(1e9 * float(np.median(t)) / per, 3),
                    "ns_per_contact_iteration_best": round(1e9 * float(min(t)) / per, 3),
                }
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
