"""Soak runs (scripts/soak.py: every frame finite, inside the drum, overlaps and kinetic energy
bounded) and what a run stopped by the solver's divergence guard leaves."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import drumflow.sim
from drumflow import pipeline
from drumflow.io import read_checkpoint, read_trajectory
from drumflow.sim import load_config
from drumflow.types import DrumflowError

from ._util import REPO, TINY, drumflow as cli, env, write

SOAK = REPO / "scripts" / "soak.py"
TINY_SOAK = ["--set", "drum.diameter=0.08", "--set", "beads.count=200", "--set", "solver.dt=0.002",
             "--set", "solver.tolerance=0.01", "--set", "protocol.settle_time=0.2", "--threads", "1"]
HAS_GUARD = hasattr(drumflow.sim, "SimulationDiverged")


def soak(tmp_path, *args, timeout=1800):
    out = tmp_path / "soak.json"
    p = subprocess.run([sys.executable, str(SOAK), *map(str, args), "--json", str(out)], capture_output=True,
                       text=True, env=env(), cwd=REPO, timeout=timeout)
    assert p.returncode in (0, 1), p.stderr[-3000:]
    return p, json.loads(out.read_text())


def test_soak_checks_every_frame_and_fails_on_a_broken_bound(tmp_path):
    p, res = soak(tmp_path, "--turns", "0.5", "--rpm", "30", *TINY_SOAK)
    assert p.returncode == 0 and res["ok"], res
    assert res["frames_checked"] == res["frames_expected"] == 10
    assert all(v is None for v in res["first_bad_frame"].values())
    assert 0 < res["worst"]["max_overlap_over_d"] < 0.1 and res["worst"]["finite"] == 0
    assert 0 < res["worst"]["kinetic_energy_J_per_m"] < res["bounds"]["kinetic_energy_J_per_m"]
    # the same run against an overlap bound no real contact meets: the first frame fails it
    p, res = soak(tmp_path, "--turns", "0.5", "--rpm", "30", *TINY_SOAK, "--overlap-bound", "1e-9")
    assert p.returncode == 1 and not res["ok"]
    assert res["first_bad_frame"]["overlap"] == 0 and res["first_bad_frame"]["finite"] is None
    assert "FAILED" in p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("rpm, turns", [(15.0, 2.0), (2.0, 0.5)])
def test_soak_quick_drum(tmp_path, rpm, turns):
    """The quick drum (1400 beads, the preset's dt and tolerance): a short version of the
    10-turn soaks at 15 and 2 rpm (python scripts/soak.py --turns 10 --rpm 15)."""
    p, res = soak(tmp_path, "--turns", turns, "--rpm", rpm, "--threads", "1")
    assert p.returncode == 0 and res["ok"], (res["first_bad_frame"], res["worst"], res["guard_stopped"])
    assert res["frames_checked"] == res["frames_expected"] == int(round(20 * turns))


# --------------------------------------------------------------------------- the divergence guard


class _StandIn(DrumflowError):
    """Raised in place of the solver's guard where this version has none yet."""


def test_a_run_stopped_by_the_guard_keeps_its_frames(tmp_path, monkeypatch):
    """simulate_to_file when the solver raises its divergence error in the recording: one-line
    DrumflowError, the frames written so far kept (readable), the file resumable from its checkpoint."""
    err = getattr(drumflow.sim, "SimulationDiverged", None)
    if err is None:
        err = _StandIn
        monkeypatch.setattr(drumflow.sim, "SimulationDiverged", err, raising=False)
    cfg = load_config(write(tmp_path / "tiny.toml", TINY))
    out = tmp_path / "run.h5"
    from drumflow.sim.solver import Solver

    real = Solver.advance
    calls = {"n": 0}

    def advance(self, n, *a, **kw):
        if self.omega != 0.0:  # rotating: the recording
            calls["n"] += 1
            if calls["n"] == 30:  # in the 15th frame (each frame: spf - 1 steps, then the last one)
                raise err("simulation diverged at t = 1.0 s (step 999): NaN velocity of bead 3")
        return real(self, n, *a, **kw)

    monkeypatch.setattr(Solver, "advance", advance)
    with pytest.raises(DrumflowError) as info:
        pipeline.simulate_to_file(cfg, out, log=lambda m: None)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{out}: simulation diverged at t = 1.0 s (step 999): NaN velocity")
    assert "the 14 frames written so far are kept" in msg
    run = read_trajectory(out)
    assert run.n_frames == 14 and np.isfinite(run.frame(-1).position).all()
    assert read_checkpoint(out).n_frames == 10


@pytest.mark.skipif(not HAS_GUARD, reason="drumflow.sim.SimulationDiverged (the solver's guard) is not in this version")
def test_a_diverging_config_ends_in_one_line_and_keeps_the_file(tmp_path):
    """A guard bound no contact can meet: the run stops at once, exit 2, one line, the file readable."""
    cfg = write(tmp_path / "diverge.toml", TINY.replace("[solver]\n", "[solver]\nguard_overlap = 1e-12\n"))
    out = tmp_path / "run.h5"
    p = cli("simulate", "--config", cfg, "--out", out, "--no-progress")
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert err[-1].startswith("drumflow simulate: error: ") and "diverged" in err[-1], err
    assert len([ln for ln in err if "error" in ln]) == 1
    assert read_trajectory(out, allow_empty=True).n_frames >= 0
