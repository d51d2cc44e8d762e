"""Cost of one numba parallel region on this machine: the floor under a parallel sweep.

The domain-parallel NLGS opens one parallel region per sweep (the interface contacts are swept
after every domain has finished).  This times a region whose threads do (almost) nothing, many
times in a row inside one compiled function, and prints microseconds per region.

    python benchmarks/parallel_overhead.py --threads 2
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from numba import get_num_threads, njit, prange, set_num_threads, threading_layer


@njit(parallel=True, cache=False)
def _regions(n_regions, part):
    for _ in range(n_regions):
        for k in prange(part.shape[0]):
            part[k] += 1.0
    return part.sum()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--regions", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    set_num_threads(args.threads)
    part = np.zeros(get_num_threads())
    _regions(10, part)  # compile
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        _regions(args.regions, part)
        times.append((time.perf_counter() - t0) / args.regions * 1e6)
    print(json.dumps({"threads": get_num_threads(), "threading_layer": threading_layer(),
                      "us_per_region_median": float(np.median(times)), "us_per_region_best": min(times),
                      "runs_us": [round(t, 2) for t in times], "cpu": platform.processor() or platform.machine()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
