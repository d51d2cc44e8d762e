"""Convergence of the drum in time step and NLGS tolerance (issues 2 and 5).

For each (dt, tolerance, seed) it simulates the drum (settle, transient, record),
coarse-grains the recorded frames and reports the observables the paper's
results rest on, with the solver's cost:

    free-surface slope theta (deg), flowing-layer thickness at x = 0 (d),
    maximum surface speed in the drum frame (sqrt(g d)), mean T in the flowing
    layer (g d), NLGS sweeps per step, steps that hit the cap, max and mean
    overlap / d, wall time per simulated second.

Settings are "dt,tolerance,seed"; the rows sharing the first row's (dt,
tolerance) give the seed-to-seed noise to judge the differences against.
Results go to OUT/study.json and a table on stdout; trajectories are kept in
OUT (reruns reuse finished ones).  One run's row is run_one of studies/_shared/convergence.py.

    python studies/convergence_study.py --preset quick --out study_quick \
        --settings 1e-3,1e-3,0 1e-3,1e-3,1 1e-3,1e-3,2 5e-4,1e-4,0 1e-3,1.666e-4,0 2e-3,1e-3,0
    python studies/convergence_study.py --preset paper --out study_paper --settings 1e-3,1e-3,0 2e-3,1e-3,0
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np


def _shared(name: str):
    """studies/_shared/<name>.py, loaded from its file: the helpers the studies share are not in the
    installed package, and the scripts edit no ``sys.path``."""
    spec = importlib.util.spec_from_file_location(f"studies_shared_{name}",
                                                  Path(__file__).resolve().with_name("_shared") / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick", choices=["quick", "paper"])
    ap.add_argument("--rpm", type=float, default=6.0)
    ap.add_argument("--settings", nargs="+", required=True,
                    help='"dt,tolerance,seed" per run; the first (dt, tolerance) is the reference')
    ap.add_argument("--domains", type=int, default=None)
    ap.add_argument("--transient-turns", type=float, default=None)
    ap.add_argument("--record-turns", type=float, default=None)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--interleave", type=int, default=None, help="solver.interleave (default: the preset's)")
    ap.add_argument("--acceleration", choices=["none", "anderson"], default=None,
                    help="solver.acceleration (default: the preset's)")
    ap.add_argument("--lanes", type=int, choices=[1, 4], default=None,
                    help="solver.lanes (default: the preset's)")
    ap.add_argument("--criterion", choices=["impulse", "velocity"], default="impulse",
                    help="NLGS stopping rule; with 'velocity' the settings' tolerance is solver.velocity_tolerance")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)

    run_one = _shared("convergence").run_one
    from drumflow.sim import preset, with_overrides

    base = with_overrides(preset(args.preset), **{
        "drum.rpm": args.rpm, "protocol.transient_turns": args.transient_turns,
        "protocol.record_turns": args.record_turns, "protocol.frames": args.frames,
        "solver.threads": args.threads, "solver.domains": args.domains,
        "solver.interleave": args.interleave, "solver.acceleration": args.acceleration,
        "solver.lanes": args.lanes})
    try:
        settings = [(float(a), float(b), int(c)) for a, b, c in (x.split(",") for x in args.settings)]
    except ValueError:
        ap.error('--settings entries must read "dt,tolerance,seed", e.g. 1e-3,1e-3,0')
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for dt, tol, seed in settings:
        tol_key = "solver.velocity_tolerance" if args.criterion == "velocity" else "solver.tolerance"
        cfg = with_overrides(base, **{"solver.dt": dt, tol_key: tol, "solver.criterion": args.criterion,
                                      "seed": seed})
        tag = "vtol" if args.criterion == "velocity" else "tol"
        acc = "" if cfg.solver.acceleration == "none" else f"_{cfg.solver.acceleration}"
        acc += "" if cfg.solver.lanes == 1 else f"_lanes{cfg.solver.lanes}"
        path = args.out / f"{args.preset}_rpm{args.rpm:g}_dt{dt:g}_{tag}{tol:g}{acc}_seed{seed}.h5"
        print(f"== dt {dt:g} s, tolerance {tol:g}, seed {seed}: {path}", file=sys.stderr, flush=True)
        rows.append(run_one(cfg, path))
        (args.out / "study.json").write_text(json.dumps({"preset": args.preset, "rpm": args.rpm,
                                                          "rows": rows}, indent=1))
    ref = [r for r in rows if (r["dt"], r["tolerance"]) == settings[0][:2]]
    keys = ["theta_deg", "flowing_thickness_d", "max_surface_speed", "mean_T_flowing"]
    noise = {k: float(np.std([r[k] for r in ref], ddof=1)) if len(ref) > 1 else float("nan") for k in keys}
    print("\n| dt (s) | tol | seed | theta (deg) | flowing layer (d) | max surface speed | mean T flowing "
          "| sweeps/step | capped | max ovl/d | mean ovl/d | wall s / sim s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['dt']:g} | {r['tolerance']:g} | {r['seed']} | {r['theta_deg']:.2f} | "
              f"{r['flowing_thickness_d']:.2f} | {r['max_surface_speed']:.3f} | {r['mean_T_flowing']:.4f} | "
              f"{r['mean_sweeps']:.0f} | {r['capped_steps']} | {r['max_overlap_over_d']:.4f} | "
              f"{(r['mean_overlap_over_d'] or 0):.5f} | {r['wall_s_per_simulated_s']:.1f} |")
    print("\nseed-to-seed standard deviation of the reference setting (the noise):",
          ", ".join(f"{k} {v:.4g}" for k, v in noise.items()))
    (args.out / "study.json").write_text(json.dumps({"preset": args.preset, "rpm": args.rpm, "rows": rows,
                                                      "noise": noise}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
