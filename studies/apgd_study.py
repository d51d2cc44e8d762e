"""Projected Jacobi and accelerated projected gradient (APGD) against the Gauss-Seidel sweeps, on one step.

A second family of acceleration schemes for the contact solve (issue 30; docs/results/performance.md
3d): instead of updating one contact after another (Gauss-Seidel, each update seeing the last), every
contact takes its projected step from the same velocities at once,

    P <- proj(y - rho D^-1 (u(y) - target)),    D = diag(W_nn, W_tt)   (the Delassus diagonal)

where u(y) are the contacts' relative velocities with the impulses y and proj puts Pn >= 0 and
|Pt| <= mu Pn, the same contact law as the sweeps (docs/method.md "Simulation"), so the fixed points
are the sweeps' solutions.  y = P is the projected Jacobi iteration; y = P_k + beta_k (P_k - P_k-1)
with Nesterov's beta and a restart when the step turns against the last change (O'Donoghue and
Candes, Found. Comput. Math. 15, 2015) is the accelerated projected gradient of Mazhar et al. (ACM
TOG 34, 2015), here with the constant step rho = 1 / lambda_max(D^-1 W) (power iteration) instead
of their line search.  Every update of an iteration is independent: parallel and SIMD-friendly
without colouring, the reason such schemes are used on GPUs.

The question is how many iterations they need for the velocity error of the sweeps at the solver's
tolerance: the error of the beads' velocities (RMS, sqrt(g d)) against a tight extrapolated solve,
as in studies/acceleration_study.py.  The count is taken against that reference (an oracle no solver
has), the best case for the Jacobi-type schemes.  numpy, one thread; the counts do not depend on the
machine.

    python studies/apgd_study.py benchmarks/.cache/flow_7183_*.npz --json out.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from drumflow.sim.step_problem import ContactProblem, one_step_problem, serial_sweeps


def _jacobi(prob, rho, iterations, error, every):
    P = prob.P0.copy()
    trace = {}
    for k in range(1, iterations + 1):
        P = prob.projected_step(P, rho)
        if k % every == 0:
            trace[k] = error(prob.velocities(P))
    return trace


def _apgd(prob, rho, iterations, error, every, restart="gradient"):
    """restart: "gradient" (the step against the last change), "residual" (the step longer than the
    one before: the fixed-point residual grew) or "none"."""
    P = prob.P0.copy()
    Y = P.copy()
    t = 1.0
    trace = {}
    restarts = 0
    last_residual = np.inf
    for k in range(1, iterations + 1):
        P_new = prob.projected_step(Y, rho)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        residual = float(((Y - P_new) ** 2).sum())
        if restart == "gradient":
            turn = float(((Y - P_new) * (P_new - P)).sum()) > 0.0
        else:
            turn = restart == "residual" and residual > last_residual
        last_residual = residual
        if turn:
            t_new, restarts = 1.0, restarts + 1  # the step turned against the last change: no momentum
            Y = P_new.copy()
        else:
            Y = P_new + ((t - 1.0) / t_new) * (P_new - P)
        P, t = P_new, t_new
        if k % every == 0:
            trace[k] = error(prob.velocities(P))
    return trace, restarts


def _first_below(trace, level):
    for k in sorted(trace):
        if trace[k] <= level:
            return k
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--iterations", type=int, default=3000)
    ap.add_argument("--every", type=int, default=10, help="error taken every this many iterations")
    ap.add_argument("--reference-sweeps", type=int, default=5000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    ci, cj, C0, V0, rb, im, iI, d = one_step_problem(args.state)
    n = V0.shape[0] - 1
    v_ref = np.sqrt(9.81 * d)
    n_beads = int((im[:n] > 0).sum())
    Cr, Vr = C0.copy(), V0.copy()
    serial_sweeps(ci, cj, Cr, Vr, rb, im, iI, 1e-10, args.reference_sweeps, accelerate=True)

    def error(V):
        dv = (V[:n_beads, :2] - Vr[:n_beads, :2]) / v_ref
        return float(np.sqrt(np.mean(np.sum(dv * dv, axis=1))))

    out = {"state": str(args.state), "contacts": int(ci.shape[0]), "beads": n_beads, "sweeps": {}, "schemes": []}
    print(f"{args.state}: {n_beads} beads, {ci.shape[0]} contacts")
    for tol in (2e-3, 1e-3, 5e-4):
        for acc in (False, True):
            C, V = C0.copy(), V0.copy()
            sw, _ = serial_sweeps(ci, cj, C, V, rb, im, iI, tol, 10_000, accelerate=acc)
            key = f"{tol:g},{'anderson' if acc else 'none'}"
            out["sweeps"][key] = {"sweeps": int(sw), "velocity_error_rms": error(V)}
            print(
                f"Gauss-Seidel tolerance {tol:g} {'anderson' if acc else 'none'}: {sw} sweeps, "
                f"error {error(V):.3e} sqrt(gd)"
            )
    # the sweeps against the same oracle: the first sweep count whose error is below each level
    levels = {f"{tol:g}": out["sweeps"][f"{tol:g},none"]["velocity_error_rms"] for tol in (2e-3, 1e-3, 5e-4)}
    for acc in (False, True):
        trace = {}
        for k in range(args.every, 401, args.every):
            C, V = C0.copy(), V0.copy()
            serial_sweeps(ci, cj, C, V, rb, im, iI, 0.0, k, accelerate=acc)
            trace[k] = error(V)
        reached = {key: _first_below(trace, lev) for key, lev in levels.items()}
        name = "Gauss-Seidel, " + ("extrapolated" if acc else "plain")
        out["schemes"].append(
            {
                "scheme": name,
                "rho_times_lambda_max": None,
                "restarts": 0,
                "iterations_to_sweeps_error": reached,
                "error_trace": {str(k): v for k, v in trace.items()},
            }
        )
        print(
            f"{name}: sweeps to the plain sweeps' error at 2e-3 / 1e-3 / 5e-4 (oracle): "
            + " / ".join(str(reached[k]) for k in levels)
        )
    print(f"warm start alone: error {error(V0):.3e} sqrt(gd)")
    out["warm_start_error"] = error(V0)

    prob = ContactProblem(ci, cj, C0, V0, rb, im, iI)
    lam = prob.lambda_max()
    out["lambda_max"] = lam
    print(f"lambda_max(D^-1 W) = {lam:.3f}")
    schemes = [
        ("projected Jacobi", "jacobi", 1.0),
        ("projected Jacobi", "jacobi", 1.9),
        ("APGD, gradient restart", "gradient", 1.0),
        ("APGD, no restart", "none", 1.0),
        ("APGD, residual restart", "residual", 1.0),
        ("APGD, gradient restart", "gradient", 1.5),
        ("APGD, residual restart", "residual", 1.5),
    ]
    print(
        "| scheme | rho lambda_max | iterations to the sweeps' error at 2e-3 / 1e-3 / 5e-4 | "
        f"error after {args.iterations} | restarts |"
    )
    print("|---|---|---|---|---|")
    for label, kind, scale in schemes:
        rho = scale / lam
        restarts = 0
        if kind == "jacobi":
            trace = _jacobi(prob, rho, args.iterations, error, args.every)
        else:
            trace, restarts = _apgd(prob, rho, args.iterations, error, args.every, restart=kind)
        reached = {k: _first_below(trace, lev) for k, lev in levels.items()}
        out["schemes"].append(
            {
                "scheme": label,
                "rho_times_lambda_max": scale,
                "restarts": int(restarts),
                "iterations_to_sweeps_error": reached,
                "error_trace": {str(k): v for k, v in trace.items()},
            }
        )
        last = trace[max(trace)]
        print(
            f"| {label} | {scale:g} | "
            + " / ".join(str(reached[k] or f">{args.iterations}") for k in levels)
            + f" | {last:.3e} | {restarts} |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
