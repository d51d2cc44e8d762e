"""Throughput of drumflow.coarse.coarse_grain on a synthetic paper-sized drum, one core.

The drum of the paper: radius 0.225 m, 7183 beads with diameters uniform in
[3.0, 3.6] mm, half filled, free surface at 20 deg.  Frames are jittered
triangular packings (a fresh jitter each frame) moving with the drum plus a
flowing layer along the surface and velocity noise; they are made before the
clock starts.  Timed: the whole coarse_grain (surface pass + field pass with
Voronoi nu and circulation q, and the extra pass of temperature="local" when
asked), after a warm-up call that compiles the numba kernels.

    python benchmarks/bench_coarse.py [--frames 40] [--temperature paper|local] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from drumflow.coarse import coarse_grain  # noqa: E402
from drumflow.types import Drum, Frame, Run  # noqa: E402

RADIUS = 0.225
N_BEADS = 7183
D_MIN, D_MAX = 3.0e-3, 3.6e-3
THETA_DEG = 20.0
OMEGA = 6 * 2 * np.pi / 60  # 6 rpm


def paper_drum_run(n_frames, seed=0):
    """Run-like synthetic trajectory of the paper drum (lab frame, SI)."""
    rng = np.random.default_rng(seed)
    diam = rng.uniform(D_MIN, D_MAX, N_BEADS)
    d = diam.mean()
    a = np.sqrt(0.5 * np.pi * RADIUS**2 / N_BEADS / (np.sqrt(3) / 2)) * 0.995
    n = int(2 * RADIUS / a) + 4
    j, i = np.mgrid[-n:n + 1, -n:n + 1]
    sites = np.column_stack(((a * (i + 0.5 * (j % 2))).ravel(), (a * np.sqrt(3) / 2 * j).ravel()))
    slope = np.tan(np.radians(THETA_DEG))  # Omega > 0: pile raised on the right
    inside = np.hypot(sites[:, 0], sites[:, 1]) < RADIUS - 0.6 * D_MAX
    sites = sites[inside]
    height = sites[:, 1] - slope * sites[:, 0]
    sites = sites[np.argsort(height)[:N_BEADS]]
    normal = np.array([-slope, 1.0]) / np.hypot(1, slope)
    downhill = -np.array([1.0, slope]) / np.hypot(1, slope)
    depth = sites @ normal - (sites @ normal).max()
    frames = []
    for k in range(n_frames):
        pos = sites + rng.normal(0, 0.06 * d, sites.shape)
        vel = OMEGA * np.column_stack((-pos[:, 1], pos[:, 0]))
        vel += (0.8 * np.sqrt(9.81 * d) * np.exp(depth / (5 * d)))[:, None] * downhill
        vel += rng.normal(0, 0.02, vel.shape)
        frames.append(Frame(step=k, time=k * 0.025, position=pos, velocity=vel))
    drum = Drum(radius=RADIUS, center=(0.0, 0.0), omega=OMEGA)
    return Run(drum=drum, diameter=diam, frame_list=tuple(frames))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--temperature", choices=("paper", "local"), default="paper")
    ap.add_argument("--json", metavar="OUT", help="write the result as JSON")
    args = ap.parse_args(argv)
    pinned = None
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        pinned = cpu
    run = paper_drum_run(args.frames)
    warm = Run(drum=run.drum, diameter=run.diameter, frame_list=run.frame_list[:2])
    t0 = time.perf_counter()
    coarse_grain([warm], temperature=args.temperature)
    t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    f = coarse_grain([run], temperature=args.temperature)
    elapsed = time.perf_counter() - t0
    bulk = (f.count > 0) & (f.z[:, None] < -5)
    result = {
        "benchmark": "coarse_grain",
        "frames_per_s": args.frames / elapsed,
        "seconds": elapsed,
        "frames": args.frames,
        "beads": N_BEADS,
        "bead_frames_per_s": args.frames * N_BEADS / elapsed,
        "settings": {"temperature": args.temperature, "cell_d": 1.0, "theta": "measured",
                     "voronoi_cap_d": f.attrs["cap_radius_d"], "threads": 1,
                     "pinned_cpu": pinned},
        "warmup_compile_s": t_warm,
        "check": {"theta_deg": f.theta_deg, "theta_true_deg": THETA_DEG,
                  "bulk_nu_median": float(np.nanmedian(f.nu[bulk])),
                  "samples": int(f.count.sum()), "outside": f.attrs["outside"]},
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "processor": platform.processor() or platform.machine(),
                    "cpu_count": os.cpu_count()},
    }
    print(f"coarse_grain: {result['frames_per_s']:.1f} frames/s "
          f"({N_BEADS} beads, {args.frames} frames in {elapsed:.2f} s, one core, "
          f"temperature={args.temperature}, Voronoi nu + circulation q)")
    print(f"  measured slope {f.theta_deg:.2f} deg (built at {THETA_DEG}), bulk nu median "
          f"{result['check']['bulk_nu_median']:.3f}; compile warm-up {t_warm:.1f} s")
    print(f"  machine: {result['machine']['platform']}, {os.cpu_count()} CPUs, "
          f"pinned to CPU {pinned}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return result


if __name__ == "__main__":
    main()
