"""Warm start extrapolated in time, against the plain warm start, on one step of a cached flow.

The solver starts each step from the previous step's impulses of the persisting contacts.  A
rotating pile changes slowly, so P1 + alpha (P1 - P2) (P1, P2: the impulses of the last two
steps, clamped to the Coulomb cone) might start closer to the solution.  For alpha in 0, 0.5, 1
this prints the sweeps to tolerance 1e-3 and the error of the bead velocities against a
20,000-sweep solve, in sqrt(g d), after 1, 10, 20, 40, 70 and 100 sweeps.

    python benchmarks/warm_start_study.py benchmarks/.cache/flow_7183_*.npz
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from drumflow.sim import Simulation, _detect, _nlgs

    data = np.load(args.state, allow_pickle=False)
    arrays = {k: data[k] for k in data.files if k not in ("attrs", "info")}
    sim = Simulation.from_checkpoint(arrays, json.loads(str(data["attrs"])))
    s = sim.solver
    s.omega = sim.config.drum.omega
    s.advance(49)
    older = s.contacts()
    s.advance(1)
    last = s.contacts()
    st = s.state
    n = st.position.shape[0]
    perm = s._ordering()
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    V = np.zeros((n + 1, 3))
    V[:n, :2] = st.velocity[perm]
    V[:n, 2] = st.spin[perm]
    rb = np.append(st.radius[perm], 0.0)
    im = np.append(s.inv_m[perm], 0.0)
    iI = np.append(s.inv_I[perm], 0.0)
    x_m = np.ascontiguousarray(st.position[perm] + s.h * (1.0 - s.theta) * V[:n, :2])
    V0 = V.copy()
    V[:n, 0] += s.h * s.gravity[0]
    V[:n, 1] += s.h * s.gravity[1]
    alert = s._alert()
    d_max = 2.0 * float(st.radius.max())
    ci_, cj_ = _detect.candidate_pairs(x_m, rb, 0.0, 0.0, s.R, alert + s.skin, d_max + alert + s.skin)
    ci, cj, nx, nz, gap = _detect.filter_candidates(x_m, rb, 0.0, 0.0, s.R, alert, ci_, cj_)
    nc = ci.shape[0]
    m = sim.config.materials
    C = np.empty((nc, _nlgs.N_COLS))
    _nlgs.assemble(ci, cj, nx, nz, gap, x_m, V0, V, rb, im, iI, 0.0, 0.0, s.omega, s.h, s.theta,
                   m.restitution_bead, m.restitution_wall, m.friction_bead, m.friction_wall, 0.0, 0.0, C)

    def impulses(contacts):
        pi, pj, ppn, ppt = s._relabel(*contacts, inv, n, n)
        pn, pt, known, _ = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
        _detect.warm_start(ci, cj, pi, pj, ppn, ppt, pn, pt)
        _detect.warm_start(ci, cj, pi, pj, np.ones(pi.size), np.ones(pi.size), known, _)
        return pn, pt, known > 0

    pn1, pt1, in1 = impulses(last)
    pn2, pt2, in2 = impulses(older)
    both = in1 & in2

    def solve(pn, pt, tol, sweeps):
        Cq = C.copy()
        Cq[:, _nlgs.PN] = pn
        Cq[:, _nlgs.PT] = pt
        Vq = V.copy()
        for c in range(nc):
            _nlgs._apply(Cq, c, ci[c], cj[c], pn[c], pt[c], Vq, rb, im, iI)
        it, _ = _nlgs.nlgs_serial(ci, cj, Cq, Vq, rb, im, iI, tol, sweeps, 1.0, 0, _nlgs.CRIT_IMPULSE, 1.0)
        return it, Vq

    _, v_best = solve(pn1, pt1, 1e-9, 20000)
    v_ref = np.sqrt(sim.config.gravity * 2.0 * float(st.radius.mean()))

    def error(Vq):
        return float(np.sqrt(((Vq[:n, :2] - v_best[:n, :2]) ** 2).sum(axis=1).mean()) / v_ref)

    out = {"state": str(args.state), "contacts": int(nc), "persisting_both_steps": int(both.sum()), "rows": []}
    print(f"{nc} contacts, {int(both.sum())} in both earlier steps")
    print("alpha  sweeps_to_1e-3  error_at_stop  error after 1/10/20/40/70/100 sweeps (sqrt(gd))")
    for alpha in (0.0, 0.5, 1.0):
        pn = np.maximum(np.where(both, pn1 + alpha * (pn1 - pn2), pn1), 0.0)
        lim = C[:, _nlgs.MU] * pn
        pt = np.clip(np.where(both, pt1 + alpha * (pt1 - pt2), pt1), -lim, lim)
        it, v_stop = solve(pn, pt, 1e-3, 20000)
        errs = [error(solve(pn, pt, 0.0, k)[1]) for k in (1, 10, 20, 40, 70, 100)]
        print(f"{alpha:5.1f}  {it:14d}  {error(v_stop):13.4f}  " + " ".join(f"{e:.4f}" for e in errs))
        out["rows"].append({"alpha": alpha, "sweeps_to_tolerance": int(it), "error_at_stop": error(v_stop),
                            "error_after_sweeps": dict(zip(("1", "10", "20", "40", "70", "100"), errs))})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
