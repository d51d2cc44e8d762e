"""How far two threads can scale on this machine, apart from drumflow: four kernels on 1 and 2 threads.

The solver's 2 threads give 1.90-1.94x one thread on the Intel Xeon of docs/results.md 3a and
1.62-1.68x on the AMD EPYC of section 3h.  Before blaming the code, this asks the machine: what do
two threads give on work that shares no data, bound by the latency of a chain of floating-point
operations in registers ("registers") and bound by the core's execution units (16 independent chains
each, "throughput"); on work that shares the cache (random reads in a table the size of the paper
drum's contact table, about 2 MB); and on work that shares the memory bus (a triad over arrays far
larger than the cache)?  Two threads on two free cores give about 2x on the first two.  Two hardware
threads of one core, or a core whose other hardware thread runs another machine's work (what a
virtual machine's two CPUs may be), still give about 2x on the latency-bound chains, which leave the
execution units half idle, but less on the throughput-bound ones, which compete for them (issue 30,
ninth session: 1.0-1.6x on one virtual machine, minute to minute).

    NUMBA_THREADING_LAYER=omp python benchmarks/thread_probe.py

Prints one JSON line per kernel: the median wall time on 1 and 2 threads of --repeat calls and the
ratio.  Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from numba import njit, prange


@njit(parallel=True, fastmath=False)
def _registers(n_chains, n_ops):
    """n_chains independent chains of n_ops multiply-adds each, in registers (no memory traffic)."""
    out = np.empty(n_chains)
    for c in prange(n_chains):
        a = 1.0 + 1e-9 * c
        b = 0.5
        x0 = 0.1
        x1 = 0.2
        x2 = 0.3
        x3 = 0.4
        for _ in range(n_ops):
            x0 = x0 * a + b
            x1 = x1 * a - b
            x2 = x2 * a + b
            x3 = x3 * a - b
        out[c] = x0 + x1 + x2 + x3
    return out


@njit(parallel=True, fastmath=False)
def _throughput(n_chunks, n_ops):
    """n_chunks chunks of 16 independent chains of n_ops multiply-adds: as many operations in flight as
    the core's floating-point units take (a chain of its own would wait on each result)."""
    out = np.empty(n_chunks)
    for c in prange(n_chunks):
        a = 1.0 + 1e-12 * c
        b = 1e-9
        x0, x1, x2, x3, x4, x5, x6, x7 = 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8
        y0, y1, y2, y3, y4, y5, y6, y7 = 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6
        for _ in range(n_ops):
            x0, x1, x2, x3 = x0 * a + b, x1 * a + b, x2 * a + b, x3 * a + b
            x4, x5, x6, x7 = x4 * a + b, x5 * a + b, x6 * a + b, x7 * a + b
            y0, y1, y2, y3 = y0 * a + b, y1 * a + b, y2 * a + b, y3 * a + b
            y4, y5, y6, y7 = y4 * a + b, y5 * a + b, y6 * a + b, y7 * a + b
        out[c] = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7 + y0 + y1 + y2 + y3 + y4 + y5 + y6 + y7
    return out


@njit(parallel=True)
def _gathers(table, index, rounds):
    """Random reads of rows of ``table`` (cache-resident), summed per chunk."""
    n_chunks = 64
    per = index.shape[0] // n_chunks
    out = np.zeros(n_chunks)
    for k in prange(n_chunks):
        s = 0.0
        for _ in range(rounds):
            for a in range(k * per, (k + 1) * per):
                r = index[a]
                s += table[r, 0] * table[r, 1] - table[r, 2]
        out[k] = s
    return out


@njit(parallel=True)
def _triad(a, b, c, rounds):
    """a = b + 3 c over arrays much larger than the cache."""
    for _ in range(rounds):
        for i in prange(a.shape[0]):
            a[i] = b[i] + 3.0 * c[i]


def _time(fn, repeat):
    fn()  # compile, warm the caches
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return float(np.median(t))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--scale", type=float, default=1.0, help="work per call, as a fraction (the tests run 1e-3)")
    ap.add_argument("--kernel", choices=["registers", "throughput", "cache", "memory"], nargs="+",
                    default=["registers", "throughput", "cache", "memory"], help="the kernels to run (default: all)")
    args = ap.parse_args(argv)

    import numba

    rng = np.random.default_rng(0)
    table = rng.random((22_000, 9))  # the paper drum's contact table: 22k rows of 9 doubles
    index = rng.integers(0, table.shape[0], max(64, int(2_000_000 * args.scale)))
    m = max(1, int(8_000_000 * args.scale))
    # 3 x 64 MB, made only for the memory kernel
    big = [np.zeros(m), rng.random(m), rng.random(m)] if "memory" in args.kernel else []
    kernels = {
        "registers (no shared resource)": ("registers", lambda: _registers(64, max(1, int(2_000_000 * args.scale)))),
        "throughput (the core's floating-point units)": (
            "throughput", lambda: _throughput(64, max(1, int(100_000 * args.scale)))),
        "random reads in a 1.6 MB table (shared L3)": ("cache", lambda: _gathers(table, index, 4)),
        "triad over 3 x 64 MB (shared memory bus)": ("memory", lambda: _triad(*big, 4)),
    }
    machine = f"{platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} cores"
    for name, (short, fn) in kernels.items():
        if short not in args.kernel:
            continue
        times = {}
        for threads in (1, 2):
            numba.set_num_threads(threads)
            times[threads] = _time(fn, args.repeat)
        print(json.dumps({"machine": machine, "kernel": name, "s_1_thread": float(f"{times[1]:.4g}"),
                          "s_2_threads": float(f"{times[2]:.4g}"), "two_over_one": round(times[1] / times[2], 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
