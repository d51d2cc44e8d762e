"""What fresh work arrays cost against kept ones: the page faults of their first touch.

A numba kernel makes six arrays of SIZE kB, touches one double per 4 kB page and drops them, --calls
times, against the same touches of six arrays made once.  The difference per page is the cost of a
page fault (the allocator hands freed arrays of this size back to the system, so a new one starts
from untouched pages).  The solver keeps its work arrays from one call of its kernels to the next
for this reason (drumflow.sim._nlgs.Workspace; docs/results/performance.md 3m).  One JSON line per size:

    python benchmarks/page_faults.py --kb 256 1024 4096
"""

from __future__ import annotations

import argparse
import json
import platform
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kb", type=int, nargs="+", default=[256, 1024, 4096], help="size of each array (kB)")
    ap.add_argument("--calls", type=int, default=20)
    args = ap.parse_args(argv)

    import numpy as np
    from numba import njit

    per_page = 512  # doubles per 4 kB page

    @njit
    def fresh(n, calls):
        s = 0.0
        for _ in range(calls):
            arrays = [np.empty(n) for _ in range(6)]
            for a in arrays:
                for i in range(0, n, per_page):
                    a[i] = 1.0
                s += a[0]
        return s

    @njit
    def kept(arrays, calls):
        s = 0.0
        for _ in range(calls):
            for a in arrays:
                for i in range(0, a.shape[0], per_page):
                    a[i] = 1.0
                s += a[0]
        return s

    for kb in args.kb:
        n = kb * 128
        arrays = tuple(np.empty(n) for _ in range(6))  # a tuple: numba takes it without reflection
        fresh(n, 1)
        kept(arrays, 1)
        t0 = time.perf_counter()
        fresh(n, args.calls)
        t_fresh = (time.perf_counter() - t0) / args.calls
        t0 = time.perf_counter()
        kept(arrays, args.calls)
        t_kept = (time.perf_counter() - t0) / args.calls
        pages = 6 * max(kb // 4, 1)
        print(json.dumps({"machine": platform.processor() or platform.machine(), "arrays": 6, "kb_each": kb,
                          "us_fresh": round(1e6 * t_fresh, 1), "us_kept": round(1e6 * t_kept, 1),
                          "us_per_page": round(1e6 * (t_fresh - t_kept) / pages, 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
