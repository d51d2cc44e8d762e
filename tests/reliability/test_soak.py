"""Soak runs (studies/soak.py: every frame finite, inside the drum, overlaps and kinetic energy
bounded) and what a run stopped by the solver's divergence guard leaves."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from drumflow import pipeline
from drumflow.io import TrajectoryWriter, read_checkpoint, read_trajectory
from drumflow.sim import SimulationDiverged, load_config
from drumflow.sim.solver import Solver
from drumflow.types import DrumflowError

from ._util import REPO, TINY, assert_same_run, drumflow as cli, env, temporaries, write

SOAK = REPO / "studies" / "soak.py"
TINY_SOAK = ["--set", "drum.diameter=0.08", "--set", "beads.count=200", "--set", "solver.dt=0.002",
             "--set", "solver.tolerance=0.01", "--set", "protocol.settle_time=0.2", "--threads", "1"]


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
    10-turn soaks at 15 and 2 rpm (python studies/soak.py --turns 10 --rpm 15)."""
    p, res = soak(tmp_path, "--turns", turns, "--rpm", rpm, "--threads", "1")
    assert p.returncode == 0 and res["ok"], (res["first_bad_frame"], res["worst"], res["guard_stopped"])
    assert res["frames_checked"] == res["frames_expected"] == int(round(20 * turns))


# --------------------------------------------------------------------------- the divergence guard
#
# simulate_to_file checkpoints after settling, every pipeline.CHECKPOINT_EVERY frames and at the end;
# a checkpoint goes to one of two slots /checkpoint/a, /checkpoint/b of the trajectory file, the
# attribute /checkpoint@current names the complete one, and the slot's _n_frames the frames written
# when it was taken (drumflow/io/h5md/writer.py, TrajectoryWriter.write_checkpoint).

TINY_FRAMES = 25  # TINY's protocol.frames


def _stored_checkpoint(path) -> tuple[str, int] | None:
    """(current slot, its _n_frames) as stored in the file, None when it holds no checkpoint."""
    with h5py.File(path, "r") as f:
        if "checkpoint" not in f:
            return None
        cur = f["checkpoint"].attrs["current"]
        cur = cur.decode() if isinstance(cur, bytes) else str(cur)
        return cur, int(f["checkpoint"][cur].attrs["_n_frames"])


@pytest.mark.parametrize("stop_after", [14, 20])
def test_a_run_stopped_by_the_guard_keeps_its_frames(tmp_path, monkeypatch, stop_after):
    """simulate_to_file when the solver's divergence guard trips in the frame after ``stop_after``:
    one-line DrumflowError, the frames written so far kept (readable), the last checkpoint the one of
    the last multiple of CHECKPOINT_EVERY frames, and the run resumed from it equal to an uninterrupted one."""
    cfg = load_config(write(tmp_path / "tiny.toml", TINY))
    assert cfg.protocol.frames == TINY_FRAMES and stop_after < TINY_FRAMES
    out = tmp_path / "run.h5"
    written, checkpoints = [0], []  # frames written; frames in the file at each checkpoint
    real_write, real_checkpoint, real_advance = (TrajectoryWriter.write, TrajectoryWriter.write_checkpoint,
                                                 Solver.advance)

    def write_frame(self, frame):
        real_write(self, frame)
        written[0] += 1

    def write_checkpoint(self, arrays, attrs=None):
        real_checkpoint(self, arrays, attrs)
        checkpoints.append((self.n_frames, attrs["phase"]))

    def advance(self, n, *a, **kw):
        if written[0] == stop_after:  # in the next frame's steps
            raise SimulationDiverged("simulation diverged at t = 1.0 s (step 999): NaN velocity of bead 3")
        return real_advance(self, n, *a, **kw)

    monkeypatch.setattr(TrajectoryWriter, "write", write_frame)
    monkeypatch.setattr(TrajectoryWriter, "write_checkpoint", write_checkpoint)
    monkeypatch.setattr(Solver, "advance", advance)
    with pytest.raises(DrumflowError) as info:
        pipeline.simulate_to_file(cfg, out, log=lambda m: None)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{out}: simulation diverged at t = 1.0 s (step 999): NaN velocity")
    assert f"the {stop_after} frames written so far are kept" in msg
    every = pipeline.CHECKPOINT_EVERY
    last = stop_after // every * every
    # one checkpoint after settling (no frame yet), then one per CHECKPOINT_EVERY frames; none at the stop
    assert checkpoints[0] == (0, "transient")
    assert [n for n, _ in checkpoints if n > 0] == list(range(every, stop_after + 1, every))
    assert [ph for n, ph in checkpoints if n > 0] == ["record"] * (stop_after // every)
    run = read_trajectory(out)
    assert run.n_frames == stop_after and np.isfinite(run.frame(-1).position).all()
    ck = read_checkpoint(out)
    assert ck.n_frames == last and ck.attrs["frames_done"] == last and ck.attrs["phase"] == "record"
    assert _stored_checkpoint(out) == ("ab"[(len(checkpoints) - 1) % 2], last)  # slots alternate, from a
    assert not pipeline.run_is_complete(out) and not temporaries(tmp_path)
    # resumed (the guard gone): from the checkpoint's frame, the frames after it written again
    monkeypatch.undo()
    pipeline.simulate_to_file(cfg, out, resume=True, log=lambda m: None)
    pipeline.simulate_to_file(cfg, tmp_path / "whole.h5", log=lambda m: None)
    assert pipeline.run_is_complete(out) and read_trajectory(out).n_frames == TINY_FRAMES
    assert read_checkpoint(out).n_frames == TINY_FRAMES and read_checkpoint(out).attrs["phase"] == "done"
    assert_same_run(out, tmp_path / "whole.h5")


def test_a_diverging_config_ends_in_one_line_and_keeps_the_file(tmp_path):
    """A guard bound no contact can meet: the run stops at once (in its first settling steps, before its
    first checkpoint), exit 2, one line, the file readable, with no frame and no checkpoint."""
    cfg = write(tmp_path / "diverge.toml", TINY.replace("[solver]\n", "[solver]\nguard_overlap = 1e-12\n"))
    out = tmp_path / "run.h5"
    p = cli("simulate", "--config", cfg, "--out", out, "--no-progress")
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert err[-1].startswith("drumflow simulate: error: ") and "diverged" in err[-1], err
    assert len([ln for ln in err if "error" in ln]) == 1
    assert "solver.guard_overlap = 1e-12" in err[-1] and "the 0 frames written so far are kept" in err[-1], err
    assert not any(ln.startswith("filled:") for ln in err), err  # it never finished settling
    assert read_trajectory(out, allow_empty=True).n_frames == 0
    assert read_checkpoint(out) is None and _stored_checkpoint(out) is None
    assert not pipeline.run_is_complete(out) and not temporaries(tmp_path)
