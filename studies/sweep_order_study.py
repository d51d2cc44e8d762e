"""Does the sweep order change one step's solution?  Straight against interleaved sweeps.

On one step of a cached flowing state (the contact problem of criterion_trace.py), the NLGS is
run to tolerance 1e-3 for each (domains, interleave) pair, and compared with a 20,000-sweep
solve: sweeps to tolerance, the RMS error of the bead velocities (sqrt(g d)), and how the error
field differs from that of the straight one-domain sweep (RMS difference and correlation).  If
the orders leave the same error, they are the same numerics, and differences between runs are
the trajectories' chaos, not a bias.

    python studies/sweep_order_study.py benchmarks/.cache/flow_7183_*.npz
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--tolerance", type=float, default=1e-3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from drumflow.sim import _nlgs
    from drumflow.sim.step_problem import one_step_problem

    ci, cj, C, V, rb, im, iI, d = one_step_problem(args.state)
    n = V.shape[0] - 1
    v_ref = np.sqrt(9.81 * d)
    def rule(tol):
        return _nlgs.SweepRule(tol=tol, max_it=20000, criterion=_nlgs.CRIT_IMPULSE, v_ref=1.0, relax=1.0,
                               symmetric=0, gamma_max=0.0)

    NO_EXTRAPOLATION = None  # solver.acceleration = "none"

    def bodies(V):
        return _nlgs.Bodies(x=None, V=V, rb=rb, im=im, iI=iI)

    Vb = V.copy()
    _nlgs.nlgs_serial(_nlgs.SweepTable(np.arange(ci.shape[0]), C.copy(), ci, cj), bodies(Vb), rule(1e-9),
                      NO_EXTRAPOLATION)
    # the internal numbering runs along x (serpentine strips), so domains by bead index are x-slabs
    x_index = np.zeros((n, 2))
    x_index[:, 0] = np.arange(n)
    errors = {}
    rows = []
    for domains in (1, 2, 4):
        splits = np.array([n * k / domains for k in range(1, domains)], float)
        for interleave in (1, 4):
            perm, starts = _nlgs.domain_order(ci, cj, x_index, splits, n, _nlgs.ORDER_LIST, 0.0, 1.0,
                                              interleave, 1024)
            Cq = C[perm].copy()
            Vq = V.copy()
            cip, cjp = ci[perm].copy(), cj[perm].copy()
            table = _nlgs.SweepTable(perm, Cq, cip, cjp)
            if domains == 1:
                it, _ = _nlgs.nlgs_serial(table, bodies(Vq), rule(args.tolerance), NO_EXTRAPOLATION)
            else:
                it, _ = _nlgs.nlgs_domains(starts, _nlgs.group_phases(domains, False), table, bodies(Vq),
                                           rule(args.tolerance), NO_EXTRAPOLATION)
            err = Vq[:n, :2] - Vb[:n, :2]
            errors[domains, interleave] = err
            base = errors[1, 1]
            row = {"domains": domains, "interleave": interleave, "sweeps": int(it),
                   "interface_contacts": int(starts[-1] - starts[-2]),
                   "velocity_error_rms": float(np.sqrt((err**2).sum(axis=1).mean()) / v_ref),
                   "mean_velocity_error": (err.mean(axis=0) / v_ref).tolist(),
                   "difference_to_straight_rms": float(np.sqrt(((err - base) ** 2).sum(axis=1).mean()) / v_ref),
                   "correlation_with_straight": float(np.corrcoef(err.ravel(), base.ravel())[0, 1])}
            rows.append(row)
            print(f"domains {domains} interleave {interleave}: {it} sweeps, error {row['velocity_error_rms']:.4f}, "
                  f"differs from the straight sweep's by {row['difference_to_straight_rms']:.4f} "
                  f"(correlation {row['correlation_with_straight']:.4f}) sqrt(gd)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"state": str(args.state), "tolerance": args.tolerance, "contacts": int(ci.shape[0]),
                       "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
