import numpy as np, numba, time
from numba import njit, prange
from numba.np.ufunc.parallel import get_thread_id as _get_thread_id
@njit(parallel=True)
def work(n, who, cs):
    old = numba.set_parallel_chunksize(cs)
    for i in prange(n):
        who[i] = _get_thread_id()
        s = 0.0
        m = 20000 if i < n // 2 else 100
        for k in range(m):
            s += np.sqrt(k + i)
        if s < 0: who[i] = -1
    numba.set_parallel_chunksize(old)
numba.set_num_threads(2)
who = np.zeros(64, np.int64)
for cs in (0, 1, 4):
    work(64, who, cs)
    t = time.perf_counter(); work(64, who, cs); dt = time.perf_counter() - t
    print(cs, round(dt * 1e3, 2), "".join(map(str, who)))
