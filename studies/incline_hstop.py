"""h_stop(theta) of the inclined plane: a flowing layer brought down to a lower slope, and whether it stops.

h_stop is the thickness below which a layer flowing down a slope of angle theta comes to rest
(Pouliquen, Phys. Fluids 11, 542, 1999; GDR MiDi 2004).  Each run: the ``incline`` preset's layer of
``count`` beads settles level, flows at ``--start-angle`` (steeper than any stop) for ``--spin-up``
seconds, then gravity is turned to ``theta`` and the layer runs for ``--watch`` seconds; it has
stopped when its mean down-slope speed falls below 1 % of sqrt(g d).  Through drumflow's public
API, without a trajectory; results to OUT/hstop.json, one entry per (count, theta), written after
each (resumable).  For each thickness the two angles that bracket the stop give h_stop there.

    python studies/incline_hstop.py --out docs/data/incline --counts 300 600 900 --angles 12 13 14 15 16 17 18
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np


def run_one(count: int, theta: float, *, start: float, spin_up: float, watch: float, threads: int) -> dict:
    from drumflow.sim import preset, simulate, with_overrides

    cfg = with_overrides(preset("incline"), **{"beads.count": count, "geometry.angle_deg": start,
                                              "geometry.transient_time": spin_up, "geometry.record_time": 0.05,
                                              "protocol.frames": 1, "solver.threads": threads})
    sim = simulate(cfg)
    t0 = time.perf_counter()
    for _ in sim:  # settle, then flow at the start angle
        pass
    st = sim.state
    d = float(sim.diameter.mean())
    g = cfg.gravity
    speed_start = float(st.velocity[:, 0].mean())
    a = math.radians(theta)
    sim.solver.gravity = (g * math.sin(a), -g * math.cos(a))
    steps = int(round(watch / cfg.solver.dt))
    chunk = max(1, steps // 40)
    series = []
    for _ in range(40):
        sim.solver.advance(chunk)
        series.append(float(st.velocity[:, 0].mean()))
    unit = math.sqrt(g * d)
    stopped = abs(series[-1]) < 0.01 * unit
    top = float(np.max(st.position[:, 1] + st.radius))
    return {"count": count, "angle_deg": theta, "start_angle_deg": start, "stopped": bool(stopped),
            "speed_at_start_m_s": speed_start, "speed_series_m_s": series,
            "speed_final_over_sqrt_gd": series[-1] / unit,
            "thickness_d": float((top - geo_base(sim)) / d), "watch_s": watch, "wall_time_s": time.perf_counter() - t0}


def geo_base(sim) -> float:
    """The top of the glued base (m)."""
    return float(sim.geometry.fixed.radius.max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--counts", type=int, nargs="+", default=[300, 600, 900])
    ap.add_argument("--angles", type=float, nargs="+", default=[12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0])
    ap.add_argument("--start-angle", type=float, default=22.0)
    ap.add_argument("--spin-up", type=float, default=1.5, help="s of flow at the start angle")
    ap.add_argument("--watch", type=float, default=4.0, help="s at the lower angle")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "hstop.json"
    data = json.loads(path.read_text()) if path.exists() else {"runs": []}
    done = {(r["count"], r["angle_deg"]) for r in data["runs"]}
    for count in a.counts:
        for theta in a.angles:
            if (count, theta) in done:
                continue
            row = run_one(count, theta, start=a.start_angle, spin_up=a.spin_up, watch=a.watch, threads=a.threads)
            data["runs"].append(row)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data))
            tmp.replace(path)
            print(f"{count} beads ({row['thickness_d']:.1f} d) at {theta:g} deg: "
                  f"{'stopped' if row['stopped'] else 'flows'} (v/sqrt(gd) {row['speed_final_over_sqrt_gd']:.3f}), "
                  f"{row['wall_time_s']:.0f} s", flush=True)
    data["h_stop"] = brackets(data["runs"])
    path.write_text(json.dumps(data))
    for b in data["h_stop"]:
        print(f"h = {b['thickness_d']:.1f} d: stops at {b['stops_at_deg']} deg, flows at {b['flows_at_deg']} deg")
    return 0


def brackets(runs) -> list:
    """Per thickness, the steepest angle where the layer stopped and the gentlest where it flowed on."""
    out = []
    for count in sorted({r["count"] for r in runs}):
        rs = [r for r in runs if r["count"] == count]
        stop = [r["angle_deg"] for r in rs if r["stopped"]]
        flow = [r["angle_deg"] for r in rs if not r["stopped"]]
        out.append({"count": count, "thickness_d": float(np.median([r["thickness_d"] for r in rs])),
                    "stops_at_deg": max(stop) if stop else None, "flows_at_deg": min(flow) if flow else None,
                    "consistent": not (stop and flow and max(stop) > min(flow))})
    return out


if __name__ == "__main__":
    raise SystemExit(main())
