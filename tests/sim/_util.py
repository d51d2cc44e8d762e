"""Helpers shared by the simulator's tests."""

from drumflow.sim import preset, with_overrides


def small_pile(**over):
    """A 120-bead pile in a 5 cm drum, 2 domains, a few steps of each phase (overrides on top)."""
    return with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 120, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.05, "protocol.record_turns": 0.02, "protocol.frames": 2,
        "solver.domains": 2, **over})
