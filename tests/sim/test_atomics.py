"""The atomic intrinsics of drumflow.sim._atomics: a counter shared by the threads of a parallel loop
hands out every value exactly once (a conservation law of the count), and a flag is taken once."""

import numba
import numpy as np
from numba import njit, prange

from drumflow.sim._atomics import fetch_add, load_acquire, take


@njit(parallel=True)
def _hand_out(n, n_threads, counter, got):
    for _t in prange(n_threads):
        while True:
            k = fetch_add(counter, 0, 1)
            if k >= n:
                break
            got[k] += 1


@njit
def _take_twice(flags, k):
    return take(flags, k), take(flags, k), load_acquire(flags, k)


def test_a_shared_counter_hands_out_every_value_once():
    n = 20_000
    counter = np.zeros(8, np.int64)
    got = np.zeros(n, np.int64)
    _hand_out(n, numba.get_num_threads(), counter, got)
    assert np.all(got == 1)
    assert counter[0] == n + numba.get_num_threads()  # each thread's last call overshoots by one


def test_a_flag_is_taken_once():
    flags = np.zeros(3, np.int64)
    assert _take_twice(flags, 1) == (0, 1, 1)
    assert flags.tolist() == [0, 1, 0]
