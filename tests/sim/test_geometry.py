"""The simulator in other geometries than the drum (drumflow.geometry; docs/method.md, "Geometries"),
against exact answers:

- a disk on a flat inclined wall (a Segment): rolls without slipping at a = (2/3) g sin(a) when
  tan(a) < 3 mu (a disk: I = m r^2 / 2), slides at a = g (sin(a) - mu cos(a)) above;
- a bead at rest on two glued base beads across the periodic boundary sits at the height of the
  triangle of their centres, and carries its weight to them (momentum balance);
- a bead crossing periodic x keeps its velocity and comes back inside the period;
- the silo's re-injection conserves the beads, counts them, and is deterministic;
- the contact-list layout: wall w is body N + w, sorted after the bead partners.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drumflow.geometry import FixedBeads, Geometry, Periodic, Reinjection, Segment
from drumflow.sim import BeadState, Solver, preset, simulate, with_overrides
from drumflow.sim._detect import candidate_pairs_into, filter_candidates, grid_of

G = 9.81
R_BEAD = 2.0e-3
RHO = 2700.0


def _config(**over):
    return with_overrides(preset("quick"), **{"solver.threads": 1, "solver.domains": 1, **over})


def _ramp(angle_deg):
    """A long flat wall through the origin, sloping down towards +x at angle_deg."""
    a = math.radians(angle_deg)
    e = np.array([math.cos(a), -math.sin(a)])
    p0, p1 = -0.5 * e, 1.5 * e
    # the beads above: on the left going p0 -> p1
    return Geometry(kind="custom", gravity=(0.0, -G), segments=(Segment(tuple(p0), tuple(p1)),),
                    box=(-1.0, -2.0, 2.0, 1.0)), e


def _disk_on_ramp(angle_deg, mu):
    geo, e = _ramp(angle_deg)
    n = np.array([-e[1], e[0]])  # the wall's normal, towards the bead
    cfg = _config(**{"materials.friction_wall": mu, "materials.restitution_wall": 0.0, "solver.tolerance": 1e-8,
                     "solver.max_iterations": 2000})
    st = BeadState(position=(0.1 * e + R_BEAD * n)[None, :], velocity=np.zeros((1, 2)), spin=np.zeros(1),
                   radius=np.array([R_BEAD]), density=RHO)
    return Solver(cfg, st, geometry=geo), e


@pytest.mark.parametrize("angle, mu, rolls", [(20.0, 0.5, True), (30.0, 0.1, False)])
def test_a_disk_on_an_inclined_segment_rolls_or_slides_at_the_exact_acceleration(angle, mu, rolls):
    s, e = _disk_on_ramp(angle, mu)
    s.advance(20)  # contact established
    v0 = float(s.state.velocity[0] @ e)
    t0 = s.state.time
    s.advance(200)
    a = (float(s.state.velocity[0] @ e) - v0) / (s.state.time - t0)
    th = math.radians(angle)
    expected = (2.0 / 3.0) * G * math.sin(th) if rolls else G * (math.sin(th) - mu * math.cos(th))
    assert a == pytest.approx(expected, rel=1e-6)
    slip = float(s.state.velocity[0] @ e) + s.state.spin[0] * R_BEAD  # rolling down +e: spin < 0
    if rolls:
        assert abs(slip) < 1e-9
    else:
        assert slip > 1e-3


def _bead_on_base(x_bead):
    """One bead above two touching glued beads of the same radius at the ends of a periodic row."""
    length = 8 * 2 * R_BEAD
    base_x = 2 * R_BEAD * (np.arange(8) + 0.5)
    geo = Geometry(kind="custom", gravity=(0.0, -G), fixed=FixedBeads(np.column_stack([base_x, np.zeros(8)]),
                                                                      np.full(8, R_BEAD)),
                   periodic=Periodic(0.0, length), box=(0.0, -R_BEAD, length, 0.05))
    cfg = _config(**{"solver.tolerance": 1e-9, "solver.max_iterations": 5000, "materials.restitution_bead": 0.0})
    st = BeadState(position=np.array([[x_bead, 2.0 * R_BEAD]]), velocity=np.zeros((1, 2)), spin=np.zeros(1),
                   radius=np.array([R_BEAD]), density=RHO)
    return Solver(cfg, st, geometry=geo), geo


def test_a_bead_rests_on_two_glued_beads_across_the_periodic_boundary():
    # placed touching both (the triangle of the three centres has sides 2r: height sqrt(3) r), it
    # must stay there: the two wall contacts, one through the periodic image, hold its weight
    z_rest = math.sqrt(3.0) * R_BEAD
    s, geo = _bead_on_base(0.0)  # between the last base bead and the first one's image
    s.state.position[0, 1] = z_rest
    s.advance(400)
    st = s.state
    assert abs(st.position[0, 1] - z_rest) < 1e-3 * G * s.h**2
    assert np.hypot(*st.velocity[0]) < 1e-9
    x = st.position[0, 0]
    assert 0.0 <= x < geo.period
    assert min(x, geo.period - x) < 1e-6  # still over the boundary, where it started
    s.reset_load()
    s.advance(50)
    load = s.take_load()
    # at rest: the glued beads carry the bead's weight (the momentum balance of the steps)
    np.testing.assert_allclose(load.wall_force, [0.0, -st.mass[0] * G], rtol=1e-6, atol=1e-12)


def test_a_bead_crossing_periodic_x_keeps_its_velocity_and_comes_back_inside():
    s, geo = _bead_on_base(geo_x := 15.5 * R_BEAD)
    del geo_x
    s.gravity = (0.0, 0.0)
    s.state.position[0, 1] = 0.02  # far above the base: free flight
    s.state.velocity[0] = (0.7, 0.0)
    s.advance(100)
    st = s.state
    assert st.velocity[0, 0] == 0.7
    expected = (15.5 * R_BEAD + 0.7 * 100 * s.h) % geo.period
    assert st.position[0, 0] == pytest.approx(expected, abs=1e-12)


def test_wall_contacts_are_bodies_after_the_beads_sorted_after_their_partners():
    geo = Geometry.silo(0.05, 0.05, 0.01, 2 * R_BEAD)
    # a bead in the left bottom corner touching both walls, and a neighbour
    x = np.array([[-0.025 + R_BEAD, R_BEAD], [-0.025 + 3 * R_BEAD, R_BEAD]])
    r = np.full(2, R_BEAD)
    walls = geo.wall_table()
    x0, z0, ncx, ncz, width = grid_of(geo.box, 5 * R_BEAD, 0.0)
    ci, cj = candidate_pairs_into(x, r, walls, 0.0, x0, z0, ncx, ncz, width, 1e-4, 5 * R_BEAD,
                                  np.empty((2, 25), np.int64))
    # bead 0: bead 1, the left wall (body 2 + 0), the left floor (2 + 1); bead 1: the left floor
    assert list(zip(ci, cj)) == [(0, 1), (0, 2), (0, 3), (1, 3)]
    ci, cj, nx, nz, gap = filter_candidates(x, r, 0, 0, 0, 1e-4, ci, cj, walls=walls)
    np.testing.assert_allclose(np.column_stack([nx, nz]), [[-1, 0], [1, 0], [0, 1], [0, 1]], atol=1e-12)
    np.testing.assert_allclose(gap, 0.0, atol=1e-15)


def _silo_run(**over):
    cfg = with_overrides(preset("silo"), **{"beads.count": 150, "geometry.width": 0.05, "geometry.height": 0.08,
                                           "geometry.outlet": 0.02, "protocol.settle_time": 0.3,
                                           "geometry.transient_time": 0.3, "geometry.record_time": 0.3,
                                           "protocol.frames": 3, "solver.threads": 1, **over})
    sim = simulate(cfg)
    frames = list(sim)
    return sim, frames


def test_the_silo_reinjects_every_fallen_bead_counts_them_and_repeats_exactly():
    sim, frames = _silo_run()
    assert sim.solver.outflow > 20  # the silo discharged
    geo = sim.geometry
    last = frames[-1].position
    assert last.shape == (150, 2)  # no bead lost
    assert np.all(last[:, 1] >= geo.inflow.z_exit - 0.1)  # none left falling for long
    s = sim.summary()
    assert s["outflow_beads"] == sim.solver.outflow
    assert s["outflow_series"] == sorted(s["outflow_series"])  # cumulative
    sim2, frames2 = _silo_run()
    np.testing.assert_array_equal(frames2[-1].position, last)
    assert sim2.solver.outflow == sim.solver.outflow


def test_reinjection_fills_free_slots_in_order_and_leaves_waiting_beads_at_rest():
    inflow = Reinjection(z_exit=-0.01, z_slot=0.1, x_min=0.0, x_max=0.03, spacing=0.01, speed=0.5, rows=1)
    pos = np.array([[0.005, 0.1], [0.0, -0.02], [0.01, -0.03], [0.02, -0.05], [0.02, 0.05]])
    vel = np.full((5, 2), -1.0)
    spin = np.ones(5)
    r = np.full(5, 0.004)
    moved = inflow.reinject(pos, vel, spin, r)
    # slot 0 (x = 0.005) is taken by bead 0: beads 1 and 2 go to slots 1 and 2, bead 3 waits
    assert list(moved) == [1, 2]
    np.testing.assert_allclose(pos[1:3], [[0.015, 0.1], [0.025, 0.1]])
    np.testing.assert_allclose(vel[1:3], [[0.0, -0.5], [0.0, -0.5]])
    np.testing.assert_array_equal(vel[3], [0.0, 0.0])
    assert pos[3, 1] == -0.05


def test_the_geometry_round_trips_through_its_stored_form():
    for geo in (Geometry.silo(0.1, 0.2, 0.02, 3.6e-3), Geometry.incline(0.132, 24.0, 3.3e-3, 0.3),
                Geometry.drum(0.1, 0.6)):
        back = Geometry.from_json(geo.to_json())
        np.testing.assert_array_equal(back.wall_table(), geo.wall_table())
        assert back.to_json() == geo.to_json()


@pytest.mark.parametrize("over, key", [({"geometry.outlet": 0.2}, "outlet"),
                                       ({"geometry.angle_deg": 95.0}, "angle_deg"),
                                       ({"geometry.kind": "chute"}, "geometry.kind")])
def test_a_bad_geometry_is_refused_naming_the_key(over, key):
    from drumflow.types import DrumflowError

    with pytest.raises(DrumflowError, match=key):
        with_overrides(preset("silo"), **over)
