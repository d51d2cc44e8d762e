"""The two NLGS stopping rules (solver.criterion) on a contact problem with a known answer.

A bead at rest on the drum floor, drum at rest: gravity gives it u_n = -g h at the start of a
step, and the first sweep's exact local solve removes it, P_n = m g h, du_n = W_nn P_n = g h.
The second sweep changes nothing.  So after one sweep the impulse rule reads |dP| / |P| = 1
and the velocity rule (RMS self velocity change over sqrt(g d)) reads g h / sqrt(g d); after
two sweeps both read 0.
"""

import math

import pytest

from .test_validation import G, Solver, one_bead


def _bead_on_floor(**over):
    r = 1.5e-3
    cfg, st = one_bead((0.0, 0.0), r=r, **{"solver.dt": 1e-3, "solver.domains": 1, **over})
    st.position[0, 1] = -(cfg.drum.radius - r)  # touching the wall at the bottom
    return cfg, st, r


@pytest.mark.parametrize("criterion", ["impulse", "velocity"])
def test_one_sweep_reads_the_analytic_residual(criterion):
    cfg, st, r = _bead_on_floor(**{"solver.criterion": criterion, "solver.max_iterations": 1})
    s = Solver(cfg, st)
    s.advance(1)
    assert s.stats.last_contacts == 1
    want = 1.0 if criterion == "impulse" else G * cfg.solver.dt / math.sqrt(G * 2.0 * r)
    assert s.stats.last_residual == pytest.approx(want, rel=1e-9)
    assert st.velocity[0, 1] == pytest.approx(0.0, abs=1e-12)  # the floor holds the bead


@pytest.mark.parametrize("criterion", ["impulse", "velocity"])
def test_second_sweep_converges_and_is_counted(criterion):
    cfg, st, _ = _bead_on_floor(**{"solver.criterion": criterion})
    s = Solver(cfg, st)
    s.advance(1)
    assert s.stats.last_iterations == 2
    assert s.stats.last_residual == 0.0
    assert s.stats.capped == 0


def test_capped_steps_are_judged_against_the_rule_in_use():
    """A step stopped by the cap counts as capped when its residual is above the active tolerance:
    the velocity rule's (g h / sqrt(g d) = 0.054 > 6e-3), not the impulse tolerance."""
    cfg, st, _ = _bead_on_floor(**{"solver.criterion": "velocity", "solver.max_iterations": 1,
                                   "solver.tolerance": 0.9})
    s = Solver(cfg, st)
    s.advance(1)
    assert s.stats.capped == 1
