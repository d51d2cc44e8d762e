"""The inclined plane: the depth profiles of steady flows and whether a layer flows at all (issue 29).

For each slope angle and bead count (layer thickness), one run of the ``incline`` preset through
drumflow's public API, without a trajectory: from rest on the level base the plane is tilted, the
layer flows for the transient, then frames are recorded.  From the recorded frames (slope frame, SI):
the mean down-slope speed per frame (steady, accelerating or stopped), and over the second half of
the record the profiles in slabs of 1 d above the base: v_x(z), the solid fraction nu(z), the shear
rate, the pressure P(z) = rho g cos(a) int_z^top nu dz and the inertial number
I = gdot d / sqrt(P / rho); mu = tan(a) everywhere in steady uniform flow (GDR MiDi 2004).  The
Bagnold fit (drumflow.stats.flow_laws.fit_bagnold) of each steady profile.  Results to
OUT/incline.json, one entry per run, written after each (resumable).

    python studies/incline_study.py --out docs/data/incline --angles 18 20 22 24 --counts 600
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np


def profiles(frames, geo, d, g):
    """Slab profiles (paper units) over the frames given: z (d), v_x (sqrt(g d)), nu, I."""
    a = math.radians(geo.params["angle_deg"])
    L = geo.params["length"]
    top = max(float(f.position[:, 1].max()) for f in frames) + d
    edges = np.arange(0.0, top + d, d)
    n = edges.size - 1
    vsum = np.zeros(n)
    cnt = np.zeros(n)
    area = np.zeros(n)
    for f in frames:
        z = f.position[:, 1]
        k = np.clip(np.floor(z / d).astype(int), 0, n - 1)
        vsum += np.bincount(k, weights=f.velocity[:, 0], minlength=n)
        cnt += np.bincount(k, minlength=n)
        area += np.bincount(k, weights=np.pi * (0.5 * frames.diameter) ** 2, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = vsum / cnt
    nu = area / (len(frames) * L * d)
    zc = 0.5 * (edges[:-1] + edges[1:])
    # pressure from the weight above, P / rho = g cos(a) int_z^top nu dz (m^2/s^2)
    above = np.cumsum(nu[::-1])[::-1] * d - 0.5 * nu * d
    p_over_rho = g * math.cos(a) * above
    gdot = np.gradient(np.where(np.isfinite(vx), vx, 0.0), d)
    with np.errstate(invalid="ignore", divide="ignore"):
        inertial = np.abs(gdot) * d / np.sqrt(p_over_rho)
    s = math.sqrt(g * d)
    return {"z_d": (zc / d).tolist(), "vx": (vx / s).tolist(), "nu": nu.tolist(), "I": inertial.tolist(),
            "count": cnt.tolist()}


class _Frames(list):
    diameter: np.ndarray


def run_one(angle: float, count: int, *, threads: int, transient: float, record: float) -> dict:
    from drumflow.sim import preset, simulate, with_overrides
    from drumflow.stats.flow_laws import fit_bagnold

    cfg = with_overrides(preset("incline"), **{"geometry.angle_deg": angle, "beads.count": count,
                                              "geometry.transient_time": transient, "geometry.record_time": record,
                                              "protocol.frames": 60, "solver.threads": threads})
    sim = simulate(cfg)
    t0 = time.perf_counter()
    frames = _Frames(sim)
    frames.diameter = sim.diameter
    geo = sim.geometry
    d = float(sim.diameter.mean())
    g = cfg.gravity
    speed = [float(f.velocity[:, 0].mean()) for f in frames]
    half = frames[len(frames) // 2:]
    half = _Frames(half)
    half.diameter = sim.diameter
    prof = profiles(half, geo, d, g)
    v1, v2 = np.mean(speed[: len(speed) // 2]), np.mean(speed[len(speed) // 2:])
    state = "stopped" if v2 < 1e-3 else ("steady" if abs(v2 - v1) < 0.05 * v2 else
                                          ("accelerating" if v2 > v1 else "decelerating"))
    out = {"angle_deg": angle, "count": count, "d_mean_m": d, "mean_speed_series": speed, "state": state,
           "speed_halves": [float(v1), float(v2)], "profile": prof, "wall_time_s": time.perf_counter() - t0,
           "mean_iterations": sim.summary()["mean_iterations"], "transient_s": transient, "record_s": record}
    nu = np.asarray(prof["nu"])
    z = np.asarray(prof["z_d"])
    bulk = np.median(nu[nu > 0.5 * nu.max()])
    h = float(z[np.flatnonzero(nu >= 0.5 * bulk).max()])  # the surface: the top slab at half the bulk
    out["surface_d"] = h
    out["thickness_d"] = h - 0.5
    if state in ("steady", "accelerating", "decelerating"):
        try:
            fit = fit_bagnold(z, np.asarray(prof["vx"]), h, z_min=2.0)
            out["bagnold"] = {"surface_speed": fit.surface_speed, "amplitude": fit.amplitude,
                              "exponent": fit.exponent, "exponent_interval": fit.exponent_interval,
                              "residual": fit.residual}
        except Exception as exc:  # a profile too short to fit: said, not hidden
            out["bagnold"] = {"error": str(exc)}
        inner = (z > 3.0) & (z < h - 3.0)
        inertial = np.asarray(prof["I"])[inner]
        out["I_bulk_median"] = float(np.nanmedian(inertial)) if inertial.size else float("nan")
        out["nu_bulk_median"] = float(np.median(nu[inner])) if inner.any() else float("nan")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--angles", type=float, nargs="+", default=[18.0, 20.0, 22.0, 24.0])
    ap.add_argument("--counts", type=int, nargs="+", default=[600])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--transient", type=float, default=4.0, help="s")
    ap.add_argument("--record", type=float, default=3.0, help="s")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "incline.json"
    data = json.loads(path.read_text()) if path.exists() else {"runs": []}
    done = {(r["angle_deg"], r["count"]) for r in data["runs"]}
    for count in a.counts:
        for angle in a.angles:
            if (angle, count) in done:
                continue
            row = run_one(angle, count, threads=a.threads, transient=a.transient, record=a.record)
            data["runs"].append(row)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data))
            tmp.replace(path)
            b = row.get("bagnold", {})
            print(f"{angle:g} deg, {count} beads: {row['state']}, speeds {row['speed_halves'][0]:.3f} -> "
                  f"{row['speed_halves'][1]:.3f} m/s, h = {row['thickness_d']:.1f} d, I = "
                  f"{row.get('I_bulk_median', float('nan')):.3f}, Bagnold exponent "
                  f"{b.get('exponent', float('nan')):.2f}, {row['wall_time_s']:.0f} s", flush=True)
    data["mu_of_I"] = mu_of_I(data["runs"])
    path.write_text(json.dumps(data))
    m = data["mu_of_I"]
    if m:
        print(f"mu = tan(a) against I over {m['runs']} steady layers: mu = {m['mu_1']:.3f} + {m['b']:.3f} I "
              f"(95 %: mu_1 [{m['mu_1_interval'][0]:.3f}, {m['mu_1_interval'][1]:.3f}], b "
              f"[{m['b_interval'][0]:.3f}, {m['b_interval'][1]:.3f}])")
    return 0


def mu_of_I(runs) -> dict:
    """mu = tan(a) against the layer's median I over the steady runs of at least 10 d: the linear
    law mu = mu_1 + b I with 95 % intervals (least squares, t quantile)."""
    from scipy.stats import t as student

    pts = [(r["I_bulk_median"], math.tan(math.radians(r["angle_deg"]))) for r in runs
           if r["state"] == "steady" and r.get("thickness_d", 0) >= 10 and np.isfinite(r.get("I_bulk_median", np.nan))]
    if len(pts) < 3:
        return {}
    x, y = map(np.asarray, zip(*pts, strict=True))
    (b, mu1), cov = np.polyfit(x, y, 1, cov=True)
    q = float(student.ppf(0.975, len(x) - 2))
    sb, sm = (float(np.sqrt(v)) for v in np.diag(cov))
    return {"mu_1": float(mu1), "b": float(b), "mu_1_interval": [mu1 - q * sm, mu1 + q * sm],
            "b_interval": [b - q * sb, b + q * sb], "runs": len(x), "I": x.tolist(), "mu": y.tolist()}


if __name__ == "__main__":
    raise SystemExit(main())
