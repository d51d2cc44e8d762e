"""numba.set_parallel_chunksize under the OpenMP layer: which thread runs each iteration of a prange whose
first half costs 200x its second (parallel_chunksize_omp.txt)."""

import time

import numba
import numpy as np
from numba import njit, prange
from numba.np.ufunc.parallel import get_thread_id


@njit(parallel=True)
def work(n, who, chunk):
    old = numba.set_parallel_chunksize(chunk)
    for i in prange(n):
        who[i] = get_thread_id()
        s = 0.0
        m = 20000 if i < n // 2 else 100
        for k in range(m):
            s += np.sqrt(k + i)
        if s < 0:
            who[i] = -1
    numba.set_parallel_chunksize(old)


numba.set_num_threads(2)
who = np.zeros(64, np.int64)
for chunk in (0, 1, 4):
    work(64, who, chunk)
    t = time.perf_counter()
    work(64, who, chunk)
    dt = time.perf_counter() - t
    print(chunk, round(dt * 1e3, 2), "".join(map(str, who)))
