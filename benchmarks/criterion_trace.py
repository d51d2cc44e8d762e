"""Impulse-based against velocity-based NLGS stopping rules, sweep by sweep, on one step.

Rebuilds one step's contact problem from a cached flowing state (bench_sim.py) with the
solver's own kernels (prediction, contact search, warm start, assembly), then sweeps it in
list order and prints, after each sweep, the solver's criterion (the relative impulse change
sqrt(sum |dP|^2 / sum |P|^2)) and two velocity measures of the same sweep: the RMS and the
largest change of a contact's relative velocity, |dP_n| W_nn and |dP_t| W_tt, in sqrt(g d).

    python benchmarks/criterion_trace.py benchmarks/.cache/flow_7183_*.npz --sweeps 300

The traced sweep is an instrumented replica of the solver's local solve; the script first
checks that it reproduces the solver's own sweep (nlgs_serial) to round-off.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from numba import njit

from drumflow.sim._nlgs import MU, PN, PT, TARGET, WNN_INV, WTT_INV, _apply, _relative_velocity


@njit(cache=True)
def _traced_sweep(ci, cj, C, V, rb, im, iI):
    num = 0.0
    den = 0.0
    dv_max = 0.0
    dv_sq = 0.0
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        un, ut = _relative_velocity(C, c, i, j, V, rb)
        pn_old = C[c, PN]
        pt_old = C[c, PT]
        pn_new = max(0.0, pn_old - (un - C[c, TARGET]) * C[c, WNN_INV])
        lim = C[c, MU] * pn_new
        pt_new = min(max(pt_old - ut * C[c, WTT_INV], -lim), lim)
        dpn = pn_new - pn_old
        dpt = pt_new - pt_old
        _apply(C, c, i, j, dpn, dpt, V, rb, im, iI)
        C[c, PN] = pn_new
        C[c, PT] = pt_new
        num += dpn * dpn + dpt * dpt
        den += pn_new * pn_new + pt_new * pt_new
        dvn = abs(dpn) / C[c, WNN_INV]
        dvt = abs(dpt) / C[c, WTT_INV]
        dv_sq += dvn * dvn + dvt * dvt
        dv_max = max(dv_max, dvn, dvt)
    return np.sqrt(num / den), dv_max, np.sqrt(dv_sq / max(ci.shape[0], 1))


def rebuild_step(state_file, steps_before=50):
    """One step's contact problem after a cached state, with the solver's own kernels.

    Runs ``steps_before`` solver steps from the state (contacts with impulses), then rebuilds the
    next step up to the sweeps: prediction, contact search, assembly.  Returns a namespace with
    the solver, the internal numbering (perm, inv), the kernels' arrays (ci, cj, C without
    impulses, V after gravity, rb, im, iI), the mean diameter d, and the caller-numbered contact
    lists of the last two steps (last, older) for the warm start; and the step's inputs to the
    kernels: positions x, intermediate positions x_m, velocities V0 at the start of the step, the
    alert distance, the Verlet candidates (cand_i, cand_j) and the contacts' nx, nz, gap.
    """
    from types import SimpleNamespace

    from drumflow.sim import Simulation, _detect, _nlgs

    data = np.load(state_file, allow_pickle=False)
    arrays = {k: data[k] for k in data.files if k not in ("attrs", "info")}
    sim = Simulation.from_checkpoint(arrays, json.loads(str(data["attrs"])))
    s = sim.solver
    s.omega = sim.config.drum.omega
    s.advance(steps_before - 1)
    older = s.contacts()
    s.advance(1)
    last = s.contacts()
    st = s.state
    n = st.position.shape[0]
    perm, inv, b = s._packed()
    V = b.V
    x_m = np.ascontiguousarray(b.x + s.h * (1.0 - s.theta) * V[:n, :2])
    V0 = V.copy()
    V[:n, 0] += s.h * s.gravity[0]
    V[:n, 1] += s.h * s.gravity[1]
    alert = s._alert()
    d_max = 2.0 * float(st.radius.max())
    ci_, cj_ = _detect.candidate_pairs(x_m, b.rb, 0.0, 0.0, s.R, alert + s.skin, d_max + alert + s.skin)
    ci, cj, nx, nz, gap = _detect.filter_candidates(x_m, b.rb, 0.0, 0.0, s.R, alert, ci_, cj_)
    C = np.empty((ci.shape[0], _nlgs.N_COLS))
    _nlgs.assemble(_nlgs.Contacts(i=ci, j=cj, nx=nx, nz=nz, gap=gap), x_m, V0, b, s._step_params(alert), C)
    C[:, _nlgs.PN] = 0.0
    C[:, _nlgs.PT] = 0.0
    return SimpleNamespace(sim=sim, solver=s, n=n, perm=perm, inv=inv, ci=ci, cj=cj, C=C, V=V, rb=b.rb,
                           im=b.im, iI=b.iI, d=2.0 * float(st.radius.mean()), last=last, older=older,
                           x=b.x, x_m=x_m, V0=V0, alert=alert, cand_i=ci_, cand_j=cj_, nx=nx, nz=nz, gap=gap)


def warm_impulses(p, contacts):
    """(Pn, Pt, found) of p's contacts from a caller-numbered contact list (0 where absent)."""
    from drumflow.sim import _detect

    nc = p.ci.shape[0]
    pi, pj, ppn, ppt = p.solver._relabel(*contacts, p.inv, p.n, p.n)
    pn, pt, found, _ = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    _detect.warm_start(p.ci, p.cj, pi, pj, ppn, ppt, pn, pt)
    _detect.warm_start(p.ci, p.cj, pi, pj, np.ones(pi.size), np.ones(pi.size), found, _)
    return pn, pt, found > 0


def with_warm_start(p, pn, pt):
    """(C, V) of problem p with the impulses (pn, pt) in the table and applied to the bodies."""
    from drumflow.sim import _nlgs

    C = p.C.copy()
    V = p.V.copy()
    _nlgs.apply_warm_start(C, _nlgs.ContactList(p.ci, p.cj, pn, pt), _nlgs.Bodies(p.x, V, p.rb, p.im, p.iI))
    return C, V


def one_step_problem(state_file):
    """(ci, cj, C, V, rb, im, iI, d) of the step after the cached state, warm start applied."""
    p = rebuild_step(state_file)
    pn, pt, _ = warm_impulses(p, p.last)
    C, V = with_warm_start(p, pn, pt)
    return p.ci, p.cj, C, V, p.rb, p.im, p.iI, p.d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--sweeps", type=int, default=300)
    ap.add_argument("--json", default=None, help="also write the trace here")
    args = ap.parse_args(argv)

    from drumflow.sim import _nlgs

    ci, cj, C, V, rb, im, iI, d = one_step_problem(args.state)
    # the replica must be the solver's sweep
    C1, V1, C2, V2 = C.copy(), V.copy(), C.copy(), V.copy()
    _nlgs.nlgs_serial(ci, cj, C1, V1, rb, im, iI, 0.0, 5, 1.0, 0, _nlgs.CRIT_IMPULSE, 1.0)
    for _ in range(5):
        _traced_sweep(ci, cj, C2, V2, rb, im, iI)
    scale = np.abs(C1[:, _nlgs.PN]).max()
    if not np.allclose(C1[:, _nlgs.PN:], C2[:, _nlgs.PN:], rtol=0, atol=1e-9 * scale):
        print("the traced sweep no longer matches the solver's: update _traced_sweep", file=sys.stderr)
        return 1
    v_ref = np.sqrt(9.81 * d)
    rows = []
    print("sweep  impulse_criterion  dv_rms/sqrt(gd)  dv_max/sqrt(gd)  ratio rms/impulse")
    for k in range(1, args.sweeps + 1):
        e, dv_max, dv_rms = _traced_sweep(ci, cj, C, V, rb, im, iI)
        rows.append((k, e, dv_rms / v_ref, dv_max / v_ref))
        if k <= 5 or k % 10 == 0:
            print(f"{k:5d}  {e:.3e}  {dv_rms / v_ref:.3e}  {dv_max / v_ref:.3e}  {dv_rms / v_ref / e:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"state": str(args.state), "contacts": int(ci.shape[0]), "d_m": d,
                       "columns": ["sweep", "impulse_criterion", "dv_rms_over_sqrt_gd", "dv_max_over_sqrt_gd"],
                       "rows": rows}, f, indent=0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
