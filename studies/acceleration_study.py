"""The extrapolation between sweeps (solver.acceleration = "anderson") against the plain sweeps, on one step.

Rebuilds one step's contact problem from a cached flowing state (benchmarks/bench_sim.py) with the
solver's own kernels (drumflow.sim.step_problem), solves it tightly for a reference, then at each
tolerance with and without the extrapolation, and prints the sweeps and the errors against the
reference: the RMS and largest error of the beads' velocities (sqrt(g d)) and the relative error
of the impulses.  The impulses of a frictional pile are not unique (a hyperstatic network), so the
velocities are what to compare; the impulse error is printed to show it.

    python studies/acceleration_study.py benchmarks/.cache/flow_7183_*.npz --json out.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from drumflow.sim.step_problem import one_step_problem, serial_sweeps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("states", nargs="+", help="flowing states cached by bench_sim.py (.npz)")
    ap.add_argument("--tolerances", nargs="+", type=float, default=[2e-3, 1.5e-3, 1e-3, 7e-4, 5e-4])
    ap.add_argument("--reference-sweeps", type=int, default=5000,
                    help="sweeps of the reference solve (extrapolated, tolerance 1e-10)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from drumflow.sim import _nlgs

    out = []
    for state in args.states:
        ci, cj, C0, V0, rb, im, iI, d = one_step_problem(state)
        n = V0.shape[0] - 1
        v_ref = np.sqrt(9.81 * d)
        Cr, Vr = C0.copy(), V0.copy()
        ref_sweeps, ref_norm = serial_sweeps(ci, cj, Cr, Vr, rb, im, iI, 1e-10, args.reference_sweeps, accelerate=True)
        P_ref = Cr[:, _nlgs.PN:]
        print(f"{state}: {n} beads, {ci.shape[0]} contacts; reference {ref_sweeps} sweeps, criterion {ref_norm:.1e}")
        print("| tolerance | acceleration | sweeps | velocity error RMS | max (sqrt(gd)) | impulse error (rel.) |")
        print("|---|---|---|---|---|---|")
        rows = []
        for tol in args.tolerances:
            for accelerate in (False, True):
                C, V = C0.copy(), V0.copy()
                sweeps, norm = serial_sweeps(ci, cj, C, V, rb, im, iI, tol, 10_000, accelerate=accelerate)
                dv = (V[:n, :2] - Vr[:n, :2]) / v_ref
                row = {"tolerance": tol, "acceleration": "anderson" if accelerate else "none", "sweeps": int(sweeps),
                       "criterion": float(norm),
                       "velocity_error_rms": float(np.sqrt(np.mean(np.sum(dv * dv, axis=1)))),
                       "velocity_error_max": float(np.sqrt(np.sum(dv * dv, axis=1)).max()),
                       "impulse_error": float(np.linalg.norm(C[:, _nlgs.PN:] - P_ref) / np.linalg.norm(P_ref))}
                rows.append(row)
                print(f"| {tol:g} | {row['acceleration']} | {sweeps} | {row['velocity_error_rms']:.3e} | "
                      f"{row['velocity_error_max']:.3e} | {row['impulse_error']:.3f} |")
        out.append({"state": str(state), "beads": int(n), "contacts": int(ci.shape[0]), "d_m": d,
                    "reference_sweeps": int(ref_sweeps), "reference_criterion": float(ref_norm), "rows": rows})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
