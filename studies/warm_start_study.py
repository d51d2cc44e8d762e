"""Warm start extrapolated in time, against the plain warm start, on one step of a cached flow.

The solver starts each step from the previous step's impulses of the persisting contacts.  A
rotating pile changes slowly, so P1 + alpha (P1 - P2) (P1, P2: the impulses of the last two
steps, clamped to the Coulomb cone) might start closer to the solution.  For alpha in 0, 0.5, 1
this prints the sweeps to tolerance 1e-3 and the error of the bead velocities against a
20,000-sweep solve, in sqrt(g d), after 1, 10, 20, 40, 70 and 100 sweeps.  A last row (alpha null in
the JSON) starts from that solve's own impulses on the contacts that persist from the step before,
0 on the new ones: the bound on what any warm start built from earlier steps (extrapolated, or
turned with the pile) could save.  Then the same from the previous step solved to 1e-10 instead of
the solver's tolerance: what the warm start inherits from a stopped solve.

    python studies/warm_start_study.py benchmarks/.cache/flow_7183_*.npz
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

    from drumflow.sim import _nlgs
    from drumflow.sim.step_problem import rebuild_step, serial_sweeps, warm_impulses, with_warm_start

    p = rebuild_step(args.state)
    n, nc, C = p.n, p.ci.shape[0], p.C
    pn1, pt1, in1 = warm_impulses(p, p.last)
    pn2, pt2, in2 = warm_impulses(p, p.older)
    both = in1 & in2

    def solve(pn, pt, tol, sweeps, table=False):
        Cq, Vq = with_warm_start(p, pn, pt)
        it, _ = serial_sweeps(p.ci, p.cj, Cq, Vq, p.rb, p.im, p.iI, tol, sweeps)
        return (it, Vq, Cq) if table else (it, Vq)

    _, v_best, c_best = solve(pn1, pt1, 1e-9, 20000, table=True)
    v_ref = np.sqrt(p.sim.config.gravity * p.d)

    def error(Vq):
        return float(np.sqrt(((Vq[:n, :2] - v_best[:n, :2]) ** 2).sum(axis=1).mean()) / v_ref)

    out = {"state": str(args.state), "contacts": int(nc), "persisting_both_steps": int(both.sum()), "rows": []}
    print(f"{nc} contacts, {int(both.sum())} in both earlier steps")
    print("alpha  sweeps_to_1e-3  error_at_stop  error after 1/10/20/40/70/100 sweeps (sqrt(gd))")
    # alpha None: the oracle, this step's own tight impulses on the contacts that persist (0 on the new
    # ones): no warm start built from earlier steps (rotated, extrapolated) can start closer
    for alpha in (0.0, 0.5, 1.0, None):
        if alpha is None:
            pn, pt = np.where(in1, c_best[:, _nlgs.PN], 0.0), np.where(in1, c_best[:, _nlgs.PT], 0.0)
        else:
            pn = np.maximum(np.where(both, pn1 + alpha * (pn1 - pn2), pn1), 0.0)
            lim = C[:, _nlgs.MU] * pn
            pt = np.clip(np.where(both, pt1 + alpha * (pt1 - pt2), pt1), -lim, lim)
        it, v_stop = solve(pn, pt, 1e-3, 20000)
        errs = [error(solve(pn, pt, 0.0, k)[1]) for k in (1, 10, 20, 40, 70, 100)]
        name = "oracle" if alpha is None else f"{alpha:5.1f}"
        print(f"{name:>6}  {it:14d}  {error(v_stop):13.4f}  " + " ".join(f"{e:.4f}" for e in errs))
        out["rows"].append({"alpha": alpha, "sweeps_to_tolerance": int(it), "error_at_stop": error(v_stop),
                            "error_after_sweeps": dict(zip(("1", "10", "20", "40", "70", "100"), errs))})
    # the previous step solved tightly (impulse tolerance 1e-10): the sweeps this step then needs from
    # its impulses separate what the warm start inherits from the previous step's stopped solve from
    # what the step itself changes (the pile turning under gravity, the flow)
    q = rebuild_step(args.state, last_tolerance=1e-10)
    qn, qt, _ = warm_impulses(q, q.last)
    Cq, Vq = with_warm_start(q, qn, qt)
    Cb, Vb = Cq.copy(), Vq.copy()
    serial_sweeps(q.ci, q.cj, Cb, Vb, q.rb, q.im, q.iI, 1e-9, 20000)
    it_q, _ = serial_sweeps(q.ci, q.cj, Cq, Vq, q.rb, q.im, q.iI, 1e-3, 20000)
    err_q = float(np.sqrt(((Vq[:n, :2] - Vb[:n, :2]) ** 2).sum(axis=1).mean()) / v_ref)
    print(f"previous step solved to 1e-10: {it_q} sweeps to 1e-3, error at stop {err_q:.4f}")
    out["previous_step_tight"] = {"sweeps_to_tolerance": int(it_q), "error_at_stop": err_q}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
