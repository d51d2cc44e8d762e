"""Fixtures shared by the simulator's tests."""

import pytest

from drumflow.sim import Solver


@pytest.fixture
def short_stretches(monkeypatch):
    """Let a small drum's sweep be interleaved (it is not with the default stretch floor)."""
    monkeypatch.setattr(Solver, "MIN_STRETCH", 16)
