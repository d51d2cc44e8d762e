"""Long runs of the quick drum (pytest -m slow, a few minutes): the physics of the steady state."""

import numpy as np
import pytest

from drumflow.sim import preset, simulate, with_overrides

pytestmark = pytest.mark.slow


def test_quick_drum_static_phase_turns_with_the_drum():
    """After the transient, beads deep in the pile move with the drum's rigid rotation
    (drum-frame speed ~ 0), the NLGS never hits its cap, and overlaps stay below 5 % of d."""
    cfg = with_overrides(preset("quick"), **{"protocol.transient_turns": 0.5, "protocol.record_turns": 0.1,
                                             "protocol.frames": 10, "solver.tolerance": 1e-3})
    sim = simulate(cfg)
    frames = list(sim)
    om = cfg.drum.omega
    R = cfg.drum.radius
    rel = []
    for f in frames:
        x, z = f.position[:, 0], f.position[:, 1]
        rigid = om * np.column_stack([-z, x])
        deep = np.hypot(x, z) > 0.7 * R  # near the wall, far below the flowing layer
        deep &= z < -0.5 * R
        rel.append(np.hypot(*(f.velocity[deep] - rigid[deep]).T))
    rel = np.concatenate(rel)
    assert np.median(rel) < 0.02 * om * R
    s = sim.summary()
    assert s["capped_steps"] == 0
    assert s["max_overlap_over_d"] < 0.05
