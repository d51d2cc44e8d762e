"""The Verlet list's test (drumflow.sim._detect.verlet_holds): whenever it says the candidate pairs
searched at the build positions still hold, every pair and wall within the alert distance at the
new positions is among them (brute force, hypothesis); it lets a list outlive the half-skin rule
when the beads move together; and the solver's contacts, hence its trajectory, are those of a
search every step."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from drumflow.sim import simulate
from drumflow.sim._detect import candidate_pairs_into, grid_of, verlet_holds, wall_table_of_drum

from ._util import small_pile

R = 0.03  # drum radius (m)
NO_WALLS = np.zeros((0, 7))


def _drum_beads(rng, n, spacing=None):
    """n beads of radius 1.5-1.8 mm in the drum: at random, or on a square lattice of the given
    spacing (m) about the centre, jittered by a tenth of the gap it leaves (pairs near the search's
    reach)."""
    r = rng.uniform(1.5e-3, 1.8e-3, n)
    if spacing is None:
        rad = np.sqrt(rng.uniform(0, 1, n)) * (R - r)
        ang = rng.uniform(0, 2 * np.pi, n)
        return np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]), r
    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    x = spacing * (np.column_stack([k % side, k // side]) - (side - 1) / 2.0)
    x += 0.1 * (spacing - 3.6e-3) * rng.uniform(-1, 1, (n, 2))
    return x, r


def _search(x, r, walls, period, box, alert, skin):
    """The solver's search at x: (pairs within alert + skin as a set, the grid, its row height)."""
    cell = 2 * r.max() + alert + skin
    grid = grid_of(box, cell, period)
    ci, cj = candidate_pairs_into(x, r, walls, period, *grid, alert + skin, cell, np.empty((len(r), 25), np.int64))
    return set(zip(ci.tolist(), cj.tolist())), grid, cell


def _within(x, r, walls, period, alert):
    """Brute force: the pairs (i, j > i) and the walls (i, n + w) within ``alert`` at x."""
    n = len(r)
    out = set()
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[i, 0] - x[j, 0]
            if period > 0:
                dx -= period * np.floor(dx / period + 0.5)
            if np.hypot(dx, x[i, 1] - x[j, 1]) - r[i] - r[j] < alert:
                out.add((i, j))
        for w in range(walls.shape[0]):
            if _wall_gap(walls[w], x[i], r[i], period) < alert:
                out.add((i, n + w))
    return out


def _wall_gap(wall, p, ri, period):
    """A bead's gap (m) to one row of the wall table: an arc seen from inside, a segment, a glued
    bead (nearest periodic image)."""
    kind, ax, az, bx, bz, radius = wall[:6]
    if kind == 0:
        return radius - np.hypot(p[0] - ax, p[1] - az) - ri
    if kind == 1:
        e = np.array([bx - ax, bz - az])
        s = np.clip(np.dot(p - (ax, az), e) / np.dot(e, e), 0.0, 1.0)
        return np.hypot(*(p - (ax, az) - s * e)) - ri
    dx = p[0] - ax
    if period > 0:
        dx -= period * np.floor(dx / period + 0.5)
    return np.hypot(dx, p[1] - az) - ri - radius


@settings(max_examples=120, deadline=None)
@given(n=st.integers(2, 70), seed=st.integers(0, 2**31 - 1), alert=st.floats(1e-4, 1e-3),
       skin_d=st.floats(0.1, 0.8), lattice=st.one_of(st.none(), st.floats(0.3, 1.6)), shift=st.floats(0.0, 2.0),
       shear=st.floats(0.0, 0.6), noise=st.floats(0.0, 0.8), jumps=st.integers(0, 3))
def test_a_list_said_to_hold_has_every_contact_in_a_drum(n, seed, alert, skin_d, lattice, shift, shear, noise,
                                                        jumps):
    """Beads in a drum, at random or on a lattice whose gaps are near the search's reach (alert +
    lattice skins), moved by a common shift, a shear and noise (in skins), a few beads jumping by
    up to 3 skins: where verlet_holds says True, the contacts and wall contacts at the new positions
    (brute force) are all candidates of the old search; where every bead moved less than half the
    skin it says True (the rule it extends)."""
    rng = np.random.default_rng(seed)
    skin = skin_d * 3.3e-3
    x_ref, r = _drum_beads(rng, n, None if lattice is None else 3.6e-3 + alert + lattice * skin)
    walls = wall_table_of_drum(0.0, 0.0, R)
    box = (-R, -R, R, R)
    cands, grid, cell = _search(x_ref, r, walls, 0.0, box, alert, skin)
    ang = rng.uniform(0, 2 * np.pi)
    disp = skin * (shift * np.array([np.cos(ang), np.sin(ang)])
                   + shear * np.column_stack([x_ref[:, 1] / (4 * r.max()), np.zeros(n)])
                   + noise * rng.uniform(-1, 1, (n, 2)))
    for i in rng.choice(n, size=min(jumps, n), replace=False):
        disp[i] += skin * rng.uniform(-3, 3, 2)
    x = x_ref + disp
    holds = verlet_holds(x, x_ref, r, walls, 0.0, *grid, cell, alert, skin)
    if holds:
        assert _within(x, r, walls, 0.0, alert) <= cands
    if np.hypot(*disp.T).max() < 0.5 * skin * (1 - 1e-6):
        assert holds


@settings(max_examples=80, deadline=None)
@given(n=st.integers(2, 60), seed=st.integers(0, 2**31 - 1), cells=st.integers(3, 7), alert=st.floats(1e-4, 1e-3),
       shift=st.floats(0.0, 2.0), noise=st.floats(0.0, 0.7), wraps=st.integers(0, 3), walls=st.booleans())
def test_a_list_said_to_hold_has_every_contact_across_periodic_x(n, seed, cells, alert, shift, noise, wraps, walls):
    """The same in a periodic strip (pairs and glued beads by their nearest image, rows that wrap
    around x), beads also beyond the period and the grid's rows, with or without walls (two glued
    beads anywhere along x, across the period's ends among them, and a flat lid), moved together by
    up to 2 skins and by noise, a few taken back into the period (moved by a whole period)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.5e-3, 1.8e-3, n)
    skin = 0.5 * 2 * r.mean()
    cell = 2 * r.max() + alert + skin
    period = cells * cell * rng.uniform(1.0, 1.3)
    height = 0.012
    table = NO_WALLS
    if walls:
        table = np.array([[2, rng.uniform(0, period), -1e-3, 0, 0, 2e-3, 0],
                          [2, rng.uniform(0, period), -1e-3, 0, 0, 1.5e-3, 0],
                          [1, -1.0, height, 1.0, height, 0, 0]])
    x_ref = np.column_stack([rng.uniform(-0.3, 1.3, n) * period, rng.uniform(-0.004, height + 0.004, n)])
    cands, grid, cell = _search(x_ref, r, table, period, (0.0, 0.0, period, height), alert, skin)
    ang = rng.uniform(0, 2 * np.pi)
    x = x_ref + skin * (shift * np.array([np.cos(ang), np.sin(ang)]) + noise * rng.uniform(-1, 1, (n, 2)))
    for i in rng.choice(n, size=min(wraps, n), replace=False):
        x[i, 0] += period * rng.choice([-1, 1])
    if verlet_holds(x, x_ref, r, table, period, *grid, cell, alert, skin):
        assert _within(x, r, table, period, alert) <= cands


def _packed_strip():
    """Beads on a square lattice of spacing 1.02 d in a periodic strip (every bead within touching
    distance of its four neighbours): (positions, radii, period)."""
    d = 2e-3
    a = 1.02 * d
    nx, nz = 24, 6
    x = np.array([[(i + 0.5) * a, (k + 0.5) * a] for k in range(nz) for i in range(nx)])
    r = np.full(len(x), d / 2)
    return x, r, nx * a


def test_beads_moving_together_keep_the_list_past_half_the_skin():
    """The whole packing moved by 0.9 skin: no two beads came closer, the list holds (the half-skin
    rule would search again); a shear of 0.3 skin between neighbouring rows also holds, 1.1 does not."""
    x, r, period = _packed_strip()
    alert, skin = 1e-4, 1e-3
    _, grid, cell = _search(x, r, NO_WALLS, period, (0.0, 0.0, period, x[:, 1].max() + 1e-3), alert, skin)
    assert verlet_holds(x + 0.9 * skin / np.sqrt(2), x, r, NO_WALLS, period, *grid, cell, alert, skin)
    row = np.rint(x[:, 1] / (x[1, 0] - x[0, 0]) - 0.5)  # 0..5
    # a cell is about 1.5 rows high, so two neighbouring cells span at most 2 row steps: 0.3 skin a
    # row stays below the skin across them, 1.1 skins a row exceed it within one cell
    for s, expect in ((0.3, True), (1.1, False)):
        shifted = x.copy()
        shifted[:, 0] += s * skin * row
        assert verlet_holds(shifted, x, r, NO_WALLS, period, *grid, cell, alert, skin) == expect


def test_two_beads_closing_in_or_a_bead_at_the_wall_force_a_search():
    """Two neighbours each moved towards the other by 0.6 skin: the list may have missed their
    contact, so it does not hold.  A lone bead moved by 2 skins: it holds while the bead stays
    clear of the wall, and not once it is within the alert of it."""
    rng = np.random.default_rng(3)
    x_ref, r = _drum_beads(rng, 40)
    walls = wall_table_of_drum(0.0, 0.0, R)
    alert, skin = 1e-4, 1e-3
    _, grid, cell = _search(x_ref, r, walls, 0.0, (-R, -R, R, R), alert, skin)
    d = np.hypot(*(x_ref[:, None] - x_ref[None]).transpose(2, 0, 1)) + np.eye(40)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    u = (x_ref[j] - x_ref[i]) / d[i, j]
    x = x_ref.copy()
    x[i] += 0.6 * skin * u
    x[j] -= 0.6 * skin * u
    assert not verlet_holds(x, x_ref, r, walls, 0.0, *grid, cell, alert, skin)
    r1 = r[:1]
    start = np.array([[R - r1[0] - alert - 2.5 * skin, 0.0]])  # 2.5 skins (and the alert) from the wall
    for step, expect in ((1.0, True), (2.0, True), (2.45, True), (2.55, False)):
        x = start + [[step * skin, 0.0]]
        assert verlet_holds(x, start, r1, walls, 0.0, *grid, cell, alert, skin) == expect


def test_the_solver_finds_the_contacts_of_a_search_every_step():
    """A flowing pile with the default skin and with no skin (a search every step): the same
    trajectory bit for bit, while the list is kept over several steps (fewer searches than steps)."""
    runs, searches = {}, {}
    for skin in (None, 0.0):
        sim = simulate(small_pile(**{"drum.rpm": 20.0}))
        if skin is not None:
            sim.solver.skin = skin
        runs[skin] = [f.position.copy() for f in sim]
        searches[skin] = int(sim.solver._cand_state[1])
    for a, b in zip(runs[None], runs[0.0]):
        np.testing.assert_array_equal(a, b)
    assert searches[None] < searches[0.0] / 4  # measured: 29 searches against 410



def test_a_new_geometry_searches_the_list_again():
    """The list's wall pairs index the wall table (j = N + w): when the solver is handed another
    geometry (the silo's outlet opens after settling, a wall fewer), the next step searches again,
    even where the beads, the numbering and the alert are those of the last search."""
    from dataclasses import replace

    sim = simulate(small_pile(**{"drum.rpm": 0.0, "protocol.settle_speed": 1e-4}))
    sim.settle()
    solver = sim.solver
    solver.advance(1)
    before = solver.list_rebuilds
    solver.advance(1)
    if solver.list_rebuilds != before:  # the numbering moved: the case needs a pile at rest
        pytest.skip("the settled pile was renumbered between calls")
    solver.geometry = replace(solver.geometry)  # the same walls, another object
    solver.advance(1)
    assert solver.list_rebuilds == before + 1


def test_a_position_gone_to_nan_forces_a_search():
    """A NaN position (a run gone bad) never passes for a list that holds, even when every other
    bead has stayed put."""
    rng = np.random.default_rng(5)
    x_ref, r = _drum_beads(rng, 30)
    walls = wall_table_of_drum(0.0, 0.0, R)
    alert, skin = 1e-4, 1e-3
    _, grid, cell = _search(x_ref, r, walls, 0.0, (-R, -R, R, R), alert, skin)
    assert verlet_holds(x_ref.copy(), x_ref, r, walls, 0.0, *grid, cell, alert, skin)
    x = x_ref.copy()
    x[7, 0] = np.nan
    assert not verlet_holds(x, x_ref, r, walls, 0.0, *grid, cell, alert, skin)


def test_a_lone_bead_reaching_a_glued_bead_across_the_period_forces_a_search():
    """A glued bead (an incline's base) at the start of a periodic strip, a lone bead near its end
    moving towards the glued bead's image across the period's end: the list holds while the bead
    stays clear of it, and not once it is within the alert."""
    period, alert, skin = 0.02, 1e-4, 1e-3
    r = np.array([1.6e-3])
    glued = np.array([[2, 0.5e-3, 0.0, 0, 0, 1.5e-3, 0]])
    cell = 2 * r.max() + alert + skin
    grid = grid_of((0.0, -0.005, period, 0.005), cell, period)
    reach = r[0] + 1.5e-3 + alert  # centre distance at which the gap is the alert
    start = np.array([[0.5e-3 + period - reach - 2.5 * skin, 0.0]])  # 2.5 skins short of the alert
    for step, expect in ((1.0, True), (2.45, True), (2.55, False)):
        x = start + [[step * skin, 0.0]]
        assert verlet_holds(x, start, r, glued, period, *grid, cell, alert, skin) == expect
