"""The step-averaged velocity recorded in each frame (displacement over the frame's last step / dt)."""

import numpy as np
import pytest

from drumflow.sim import preset, simulate, with_overrides

G = 9.81


def test_step_mean_velocity_of_a_free_fall_is_the_theta_scheme_average():
    """Analytic: in free flight v_end = v0 - g t, and the theta-scheme displacement over the last
    step is h ((1 - theta) v_n + theta v_{n+1}), so v_mean = v_end + (1 - theta) h g (upwards)."""
    dt, theta = 1e-3, 0.5
    cfg = with_overrides(preset("quick"), **{
        "beads.count": 1, "drum.rpm": 0.0, "solver.dt": dt, "solver.theta": theta,
        "protocol.settle_time": 0.01, "protocol.transient_turns": 0.0,
        "protocol.record_turns": 0.05, "protocol.frames": 5})
    sim = simulate(cfg)
    sim.settle()
    sim.state.position[:] = 0.0          # release the bead at the drum centre, at rest
    sim.state.velocity[:] = 0.0
    sim.solver.set_contacts(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0), np.empty(0))
    t0 = sim.state.time
    frames = list(sim)
    assert len(frames) == 5
    for fr in frames:
        t = fr.time - t0
        assert fr.velocity[0, 1] == pytest.approx(-G * t, abs=1e-12)
        assert fr.step_mean_velocity[0, 1] == pytest.approx(-G * t + (1 - theta) * dt * G, abs=1e-12)
        assert fr.step_mean_velocity[0, 0] == 0.0
        assert fr.position[0, 1] > -cfg.drum.radius + 0.01  # still in flight


def test_frames_in_a_flowing_drum_carry_both_velocities():
    cfg = with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 60, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.05, "protocol.record_turns": 0.05, "protocol.frames": 4})
    frames = list(simulate(cfg))
    for fr in frames:
        assert fr.step_mean_velocity.shape == fr.velocity.shape
        assert np.isfinite(fr.step_mean_velocity).all()
        # one step changes a velocity by at most a few m/s in this 5 cm drum
        assert np.abs(fr.step_mean_velocity - fr.velocity).max() < 1.0
