"""The warm start's impulses put into the velocities (drumflow.sim._nlgs.apply_warm_start): summed by
blocks of beads in parallel, each bead's terms in list order, so the velocities are those of one
pass in list order through the sweep's own update (_nlgs._apply), bit for bit, whatever the parts."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from drumflow.sim import _nlgs
from drumflow.sim._detect import _U

from ._util import random_contact_list


@njit
def _in_list_order(C, ci, cj, pn, pt, V, rb, im, iI):
    """What apply_warm_start computes, one contact after the other through _apply."""
    for a in range(ci.shape[0]):
        c = _U(a)
        C[c, _nlgs.PN] = pn[c]
        C[c, _nlgs.PT] = pt[c]
        if pn[c] != 0.0 or pt[c] != 0.0:
            _nlgs._apply(C, c, _U(ci[c]), _U(cj[c]), pn[c], pt[c], V, rb, im, iI)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_warm_start_by_blocks_of_beads_is_the_list_order_pass_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n, n_walls = 80, 3
    ci, cj = random_contact_list(rng, n, n_walls, 200)
    m = ci.shape[0]
    C = np.zeros((m, _nlgs.N_COLS))
    angle = rng.uniform(0.0, 2.0 * np.pi, m)
    C[:, _nlgs.NX], C[:, _nlgs.NZ] = np.cos(angle), np.sin(angle)
    pn, pt = rng.uniform(0.0, 1e-3, m), rng.uniform(-1e-3, 1e-3, m)
    pn[::5] = 0.0
    pt[::5] = 0.0  # contacts without impulse move nothing
    V = np.zeros((n + n_walls, 3))
    V[:n] = rng.normal(0.0, 0.1, (n, 3))
    rb = np.append(rng.uniform(1e-3, 2e-3, n), [0.0, 0.0, 1.5e-3])  # the last wall a glued bead
    im = np.append(rng.uniform(50.0, 200.0, n), np.zeros(n_walls))
    iI = np.append(rng.uniform(1e5, 1e6, n), np.zeros(n_walls))
    C_want, V_want = C.copy(), V.copy()
    _in_list_order(C_want, ci, cj, pn, pt, V_want, rb, im, iI)
    for parts in (1, 2, 3, 7, n + 5):
        C_got, V_got = C.copy(), V.copy()
        _nlgs.apply_warm_start(C_got, _nlgs.ContactList(ci, cj, pn, pt),
                               _nlgs.Bodies(np.zeros((n, 2)), V_got, rb, im, iI), parts)
        assert np.array_equal(C_got, C_want), parts
        assert np.array_equal(V_got, V_want), parts  # the walls' rows among them: unchanged
