"""The silo's discharge against its outlet width, fitted to the 2D Beverloo law (issue 29).

Each outlet is one run of the ``silo`` preset (wider: 45 d, 1500 beads, so that the largest outlet
stays far from the walls), simulated through drumflow's public API without writing a trajectory:
the re-injection counts give the discharge (beads/s), the settled fill the bulk packing fraction.
Results go to OUT/beverloo.json, one entry per outlet, written after each run (a rerun skips the
outlets done: resumable); the fit (drumflow.stats.flow_laws.fit_beverloo) is made from whatever
is there.  docs/results.md, "Other flows", reports it; rerun:

    python studies/silo_beverloo.py --out docs/data/silo            # about 3 min per outlet, 1 thread
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

OUTLETS_D = (4.0, 5.0, 6.0, 7.0, 8.0, 10.0)  # outlet widths in mean diameters
STEADY = 0.2  # the largest relative difference of the discharge between the record's two halves


def run_outlet(outlet_d: float, *, threads: int, record_time: float, transient_time: float) -> dict:
    from drumflow.sim import preset, simulate, with_overrides

    base = preset("silo")
    d = base.beads.d_mean
    cfg = with_overrides(base, **{"beads.count": 1500, "geometry.width": 45 * d, "geometry.height": 0.20,
                                  "geometry.outlet": outlet_d * d, "geometry.transient_time": transient_time,
                                  "geometry.record_time": record_time, "protocol.frames": 100,
                                  "solver.threads": threads})
    sim = simulate(cfg)
    t0 = time.perf_counter()
    for _ in sim:
        pass
    s = sim.summary()
    from drumflow.stats.flow_laws import discharge_rate

    dt_frame = sim.steps_per_frame * cfg.solver.dt
    rate, err, drift = discharge_rate(s["outflow_series"], dt_frame)
    b = cfg.beads
    return {"outlet_d": outlet_d, "outlet_m": outlet_d * d, "d_mean_m": d, "mean_area_m2": b.mean_area,
            "density": b.density, "packing_fraction_settled": sim.fill.packing_fraction,
            "beads_per_s": rate, "beads_per_s_error": err, "half_difference": drift,
            "mean_iterations": s["mean_iterations"], "capped_steps": s["capped_steps"],
            "max_overlap_over_d": s["max_overlap_over_d"], "wall_time_s": time.perf_counter() - t0,
            "record_time_s": record_time, "transient_time_s": transient_time,
            "config": json.loads(cfg.to_json())}


def scaled_discharge(row: dict) -> tuple[float, float]:
    """q = Q / (rho_2D sqrt(g) d^(3/2)) and its error: Q = beads/s x mean area x rho, rho_2D = nu rho."""
    g = 9.81
    scale = row["mean_area_m2"] / (row["packing_fraction_settled"] * math.sqrt(g) * row["d_mean_m"] ** 1.5)
    return row["beads_per_s"] * scale, row["beads_per_s_error"] * scale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder of beverloo.json")
    ap.add_argument("--outlets", type=float, nargs="+", default=list(OUTLETS_D), help="outlet widths (d)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--record-time", type=float, default=6.0, help="s")
    ap.add_argument("--transient-time", type=float, default=3.0, help="s")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "beverloo.json"
    data = json.loads(path.read_text()) if path.exists() else {"runs": []}
    done = {r["outlet_d"] for r in data["runs"]}
    for D in a.outlets:
        if D in done:
            continue
        row = run_outlet(D, threads=a.threads, record_time=a.record_time, transient_time=a.transient_time)
        data["runs"].append(row)
        data["runs"].sort(key=lambda r: r["outlet_d"])
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1))
        tmp.replace(path)
        print(f"D = {D:g} d: {row['beads_per_s']:.1f} +- {row['beads_per_s_error']:.1f} beads/s "
              f"(halves differ by {100 * row['half_difference']:.1f} %), {row['wall_time_s']:.0f} s", flush=True)
    # an outlet near clogging flows in bursts (its two halves differ by more than STEADY): reported,
    # not fitted, as Beverloo's law is for continuous flow
    steady = [r for r in data["runs"] if abs(r["half_difference"]) <= STEADY]
    if len(steady) >= 3:
        from drumflow.stats.flow_laws import fit_beverloo

        q, qe = zip(*(scaled_discharge(r) for r in steady), strict=True)
        fit = fit_beverloo([r["outlet_d"] for r in steady], q, qe)
        data["fit"] = {"C": fit.C, "k": fit.k, "C_interval": fit.C_interval, "k_interval": fit.k_interval,
                       "outlets_d": [r["outlet_d"] for r in steady], "q": list(q), "q_error": list(qe),
                       "residual": fit.residual, "steady_rule": f"|half_difference| <= {STEADY}"}
        path.write_text(json.dumps(data, indent=1))
        print(f"Beverloo: C = {fit.C:.3f} [{fit.C_interval[0]:.3f}, {fit.C_interval[1]:.3f}], "
              f"k = {fit.k:.2f} [{fit.k_interval[0]:.2f}, {fit.k_interval[1]:.2f}], residual {fit.residual:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
