"""Helpers shared by the simulator's tests."""

import numpy as np

from drumflow.sim import preset, with_overrides


def small_pile(**over):
    """A 120-bead pile in a 5 cm drum, 2 domains, a few steps of each phase (overrides on top)."""
    return with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 120, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.05, "protocol.record_turns": 0.02, "protocol.frames": 2,
        "solver.domains": 2, **over})


def random_contact_list(rng, n, n_walls, m):
    """m contacts as the filter writes them: distinct pairs sorted by (i, j), bead i < body j, wall w as
    j = n + w."""
    pairs = set()
    while len(pairs) < m:
        i = int(rng.integers(0, n))
        pairs.add((i, int(rng.integers(i + 1, n + n_walls))))
    ci, cj = (np.array(a, np.int64) for a in zip(*sorted(pairs)))
    return ci, cj
