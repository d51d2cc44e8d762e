"""Helpers of the reliability tests: the real command line as a subprocess, tiny configurations,
bit-for-bit comparison of trajectories."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from drumflow.io import read_checkpoint, read_trajectory

REPO = Path(__file__).resolve().parents[2]
DRUMFLOW = [sys.executable, "-m", "drumflow.cli"]

# 60 beads in a 5 cm drum, 25 frames: a run of about 400 steps (seconds on one thread);
# checkpoints after settling, at frames 10 and 20, at the end, and with the summary.
TINY = """preset = "quick"
[drum]
diameter = 0.05
rpm = 10.0
[beads]
count = 60
[solver]
threads = 1
[protocol]
settle_time = 0.2
transient_turns = 0.02
record_turns = 0.05
frames = 25
"""

# 200 beads, 15 frames: enough for the closure to fit (a sweep's fields), seconds per member.
TINY_SWEEP = """preset = "quick"
[drum]
diameter = 0.08
rpm = 30.0
[beads]
count = 200
[solver]
dt = 0.002
tolerance = 0.01
threads = 1
[protocol]
settle_time = 0.2
transient_turns = 0.15
record_turns = 0.15
frames = 15
"""


def env(**extra) -> dict:
    """The environment of a drumflow subprocess: one numba thread, no fault armed unless given."""
    e = {k: v for k, v in os.environ.items() if not k.startswith("DRUMFLOW_KILL")}
    e.update(NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONFAULTHANDLER="0")
    e.update({k: str(v) for k, v in extra.items()})
    return e


def drumflow(*args, kill_at: str | None = None, kill_once=None, timeout: float = 240, cwd=None, **extra_env):
    """Run ``python -m drumflow.cli ARGS``; returns the CompletedProcess (text)."""
    extra = dict(extra_env)
    if kill_at:
        extra["DRUMFLOW_KILL_AT"] = kill_at
    if kill_once:
        extra["DRUMFLOW_KILL_ONCE"] = kill_once
    return subprocess.run([*DRUMFLOW, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=env(**extra), cwd=cwd or REPO)


def killed(proc) -> bool:
    return proc.returncode == -signal.SIGKILL


def ok(proc) -> None:
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout: {proc.stdout[-2000:]}\nstderr: {proc.stderr[-3000:]}"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def assert_same_run(a_path, b_path) -> None:
    """Two trajectories bit-identical: every frame's step, time, position, velocity and spin, and the
    final checkpoint's state."""
    a, b = read_trajectory(a_path), read_trajectory(b_path)
    assert a.n_frames == b.n_frames, (a.n_frames, b.n_frames)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_array_equal(a.times, b.times)
    for fa, fb in zip(a.frames(), b.frames()):
        np.testing.assert_array_equal(fa.position, fb.position)
        np.testing.assert_array_equal(fa.velocity, fb.velocity)
        np.testing.assert_array_equal(fa.angular_velocity, fb.angular_velocity)
    with h5py.File(a_path, "r") as fa, h5py.File(b_path, "r") as fb:
        sm = "particles/beads/velocity_step_mean/value"
        np.testing.assert_array_equal(fa[sm][()], fb[sm][()])
    ca, cb = read_checkpoint(a_path), read_checkpoint(b_path)
    assert ca.attrs["phase"] == cb.attrs["phase"] == "done"
    assert ca.attrs["step"] == cb.attrs["step"] and ca.attrs["time"] == cb.attrs["time"]
    for name in ("position", "velocity", "spin"):
        np.testing.assert_array_equal(ca.arrays[name], cb.arrays[name])
    assert a.config_hash == b.config_hash is not None


def readable(path) -> None:
    """The file opens with h5py and drumflow's readers (its frames, if any, and its checkpoint)."""
    with h5py.File(path, "r") as f:
        assert "h5md" in f
    ck = read_checkpoint(path)
    n = read_trajectory(path, allow_empty=True).n_frames
    if ck is not None:
        assert ck.n_frames <= n


def temporaries(directory: Path) -> list[Path]:
    return sorted(directory.glob(".*.tmp-*"))
