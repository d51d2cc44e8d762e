"""H5MD trajectories: layout, round trips, crash safety, resume, validation errors."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from drumflow.io import (
    H5MDRun,
    TrajectoryWriter,
    copy_trajectory,
    read_checkpoint,
    read_trajectory,
)
from drumflow.types import Drum, DrumflowError, Frame, Run

from .conftest import DRUM, make_diameter, make_frames

REPO = Path(__file__).resolve().parents[2]


def write_run(path, frames, diameter, drum=DRUM, **kw):
    with TrajectoryWriter(path, drum, diameter, **kw) as w:
        for fr in frames:
            w.write(fr)
    return path


def assert_frames_equal(got, want):
    assert got.step == want.step
    assert got.time == want.time
    np.testing.assert_array_equal(got.position, want.position)
    np.testing.assert_array_equal(got.velocity, want.velocity)
    if want.angular_velocity is None:
        assert got.angular_velocity is None
    else:
        np.testing.assert_array_equal(got.angular_velocity, want.angular_velocity)


# --------------------------------------------------------------------------- layout


def test_layout_follows_docs_formats(tmp_path):
    frames = make_frames(6, 3)
    d = make_diameter(6)
    p = write_run(tmp_path / "run.h5", frames, d, config_json='{"rpm": 6}', author="tester")
    with h5py.File(p, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/author"].attrs["name"] == "tester"
        assert f["h5md/creator"].attrs["name"] == "drumflow"
        assert isinstance(f["h5md/creator"].attrs["version"], str) and f["h5md/creator"].attrs["version"]
        box = f["particles/beads/box"]
        assert int(box.attrs["dimension"]) == 2
        assert [b.decode() if isinstance(b, bytes) else b for b in box.attrs["boundary"]] == ["none", "none"]
        for name, shape, unit in (
            ("position", (3, 6, 2), "m"),
            ("velocity", (3, 6, 2), "m/s"),
            ("angular_velocity", (3, 6), "rad/s"),
        ):
            g = f[f"particles/beads/{name}"]
            assert g["value"].shape == shape
            assert g["value"].maxshape[0] is None and g["value"].chunks is not None
            assert g["value"].attrs["unit"] == unit
            assert g["step"].dtype.kind == "i" and list(g["step"][()]) == [7, 107, 207]
            assert g["time"].dtype.kind == "f" and g["time"].attrs["unit"] == "s"
            np.testing.assert_array_equal(g["time"][()], [0.5, 0.51, 0.52])
        np.testing.assert_array_equal(f["particles/beads/diameter"][()], d)
        assert f["particles/beads/diameter"].attrs["unit"] == "m"
        dr = f["parameters/drum"].attrs
        assert float(dr["radius"]) == DRUM.radius
        np.testing.assert_array_equal(dr["center"], DRUM.center)
        assert float(dr["omega"]) == DRUM.omega
        np.testing.assert_array_equal(dr["gravity"], DRUM.gravity)
        assert json.loads(dr["config"]) == {"rpm": 6}


def test_without_angular_velocity_group_absent(tmp_path):
    frames = make_frames(4, 2, spins=False)
    p = write_run(tmp_path / "r.h5", frames, make_diameter(4), with_angular_velocity=False)
    with h5py.File(p, "r") as f:
        assert "angular_velocity" not in f["particles/beads"]
    run = read_trajectory(p)
    assert not run.has_angular_velocity
    for got, want in zip(run.frames(), frames):
        assert_frames_equal(got, want)


# --------------------------------------------------------------------------- round trips


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n_beads=st.integers(1, 40), n_frames=st.integers(1, 7), spins=st.booleans(), seed=st.integers(0, 2**16))
def test_round_trip_random_shapes(tmp_path, n_beads, n_frames, spins, seed):
    frames = make_frames(n_beads, n_frames, seed=seed, spins=spins)
    d = make_diameter(n_beads, seed)
    p = tmp_path / f"rt_{n_beads}_{n_frames}_{spins}_{seed}.h5"
    write_run(p, frames, d, force=True, with_angular_velocity=spins, config_json=f'{{"seed": {seed:d}}}')
    run = read_trajectory(p)
    assert run.n_frames == n_frames == len(run)
    assert run.drum == DRUM
    np.testing.assert_array_equal(run.diameter, d)
    assert json.loads(run.config_json) == {"seed": seed} == run.config
    got = list(run.frames())
    assert len(got) == n_frames
    for g, w in zip(got, frames):
        assert_frames_equal(g, w)
    assert_frames_equal(run.frame(n_frames - 1), frames[-1])
    assert_frames_equal(run.frame(-1), frames[-1])


def test_frames_is_a_fresh_iterator_each_call(tmp_path):
    frames = make_frames(5, 4)
    run = read_trajectory(write_run(tmp_path / "r.h5", frames, make_diameter(5)))
    it1, it2 = run.frames(), run.frames()
    assert it1 is not it2
    a = next(it1)
    b = [f.step for f in it2]
    assert b == [f.step for f in frames]
    assert a.step == frames[0].step
    assert [f.step for f in it1] == [f.step for f in frames[1:]]
    assert [f.step for f in run.frames(1, None, 2)] == [frames[1].step, frames[3].step]
    with pytest.raises(DrumflowError, match="out of range"):
        run.frame(4)


def test_reader_is_picklable_and_runlike(tmp_path):
    frames = make_frames(3, 2)
    run = read_trajectory(write_run(tmp_path / "r.h5", frames, make_diameter(3)))
    clone = pickle.loads(pickle.dumps(run))
    assert isinstance(clone, H5MDRun)
    for g, w in zip(clone.frames(), frames):
        assert_frames_equal(g, w)
    mem = run.to_run()
    assert isinstance(mem, Run) and mem.n_frames == 2
    assert_frames_equal(mem.frame_list[1], frames[1])


def test_copy_trajectory_from_in_memory_run(tmp_path):
    frames = make_frames(4, 3)
    run = Run(drum=DRUM, diameter=make_diameter(4), frame_list=tuple(frames))
    p = copy_trajectory(run, tmp_path / "c.h5", config_json='{"a": 1}')
    back = read_trajectory(p)
    for g, w in zip(back.frames(), frames):
        assert_frames_equal(g, w)


def test_a_copied_simulation_keeps_its_config_hash(tmp_path):
    """A trajectory read back and copied keeps the hash its simulation stored (which leaves out
    solver.threads), so the copy is still recognised as made with that configuration; a copy given
    another configuration is hashed afresh."""
    from drumflow import pipeline
    from drumflow.sim import preset, with_overrides

    config = with_overrides(preset("quick"), **{"solver.threads": 3})
    src = tmp_path / "src.h5"
    with TrajectoryWriter(src, DRUM, make_diameter(4), config_json=config.to_json(),
                          config_hash=pipeline.sim_config_hash(config)) as w:
        for fr in make_frames(4, 2):
            w.write(fr)
    copy = copy_trajectory(read_trajectory(src), tmp_path / "copy.h5")
    assert read_trajectory(copy).config_hash == pipeline.sim_config_hash(config)
    pipeline.check_run_config(copy, config)  # accepted: same configuration
    other = copy_trajectory(read_trajectory(src), tmp_path / "other.h5", config_json='{"a": 1}')
    assert read_trajectory(other).config_hash != read_trajectory(copy).config_hash


def test_writer_rejects_bad_frames(tmp_path):
    d = make_diameter(3)
    fr = make_frames(3, 1)[0]
    with TrajectoryWriter(tmp_path / "w.h5", DRUM, d) as w:
        with pytest.raises(DrumflowError, match=r"position has shape \(2, 2\), expected \(3, 2\)"):
            w.write(Frame(0, 0.0, fr.position[:2], fr.velocity, fr.angular_velocity))
        bad = fr.position.copy()
        bad[1, 0] = np.nan
        with pytest.raises(DrumflowError, match="non-finite position of bead 1"):
            w.write(Frame(0, 0.0, bad, fr.velocity, fr.angular_velocity))
        with pytest.raises(DrumflowError, match="no angular_velocity"):
            w.write(Frame(0, 0.0, fr.position, fr.velocity, None))
        w.write(fr)
        assert w.n_frames == 1
    assert read_trajectory(tmp_path / "w.h5").n_frames == 1


# --------------------------------------------------------------------------- overwrite, append, checkpoints


def test_refuses_to_overwrite_without_force(tmp_path):
    p = write_run(tmp_path / "r.h5", make_frames(3, 2), make_diameter(3))
    before = p.read_bytes()
    with pytest.raises(DrumflowError) as e:
        TrajectoryWriter(p, DRUM, make_diameter(3))
    msg = str(e.value)
    assert str(p) in msg and "--force" in msg and "\n" not in msg
    assert p.read_bytes() == before
    write_run(p, make_frames(3, 1, seed=9), make_diameter(3), force=True)
    assert read_trajectory(p).n_frames == 1


def test_append_continues_the_file(tmp_path):
    frames = make_frames(5, 6)
    d = make_diameter(5)
    p = write_run(tmp_path / "r.h5", frames[:4], d, config_json='{"v": 1}')
    with TrajectoryWriter(p, DRUM, d, append=True) as w:
        assert w.n_frames == 4
        for fr in frames[4:]:
            w.write(fr)
    run = read_trajectory(p)
    assert run.n_frames == 6 and run.config == {"v": 1}
    for g, w_ in zip(run.frames(), frames):
        assert_frames_equal(g, w_)


def test_append_checks_beads_drum_and_spins(tmp_path):
    d = make_diameter(5)
    p = write_run(tmp_path / "r.h5", make_frames(5, 2), d)
    with pytest.raises(DrumflowError, match="has 5 beads, the writer 4"):
        TrajectoryWriter(p, DRUM, d[:4], append=True)
    with pytest.raises(DrumflowError, match="drum .* differs"):
        TrajectoryWriter(p, Drum(radius=0.06), d, append=True)
    with pytest.raises(DrumflowError, match="diameters differ"):
        TrajectoryWriter(p, DRUM, d * 1.01, append=True)
    with pytest.raises(DrumflowError, match="angular_velocity"):
        TrajectoryWriter(p, DRUM, d, append=True, with_angular_velocity=False)
    with pytest.raises(DrumflowError, match="does not exist"):
        TrajectoryWriter(tmp_path / "nope.h5", DRUM, d, append=True)


def test_checkpoint_round_trip_and_replacement(tmp_path):
    d = make_diameter(4)
    frames = make_frames(4, 3)
    p = tmp_path / "ck.h5"
    rng_state = np.random.default_rng(5).bit_generator.state
    assert read_checkpoint(write_run(tmp_path / "none.h5", frames[:1], d)) is None
    with TrajectoryWriter(p, DRUM, d) as w:
        w.write(frames[0])
        w.write_checkpoint(
            {"position": frames[0].position, "impulses": np.arange(7.0), "pairs": np.arange(14).reshape(7, 2),
             "n": np.int64(3)},
            {"step": 7, "time": 0.5, "rng": rng_state, "note": "after frame 0", "flag": True},
        )
        assert read_checkpoint(p).n_frames == 1  # readable while the writer holds the file
        w.write(frames[1])
        w.write(frames[2])
        w.write_checkpoint({"position": frames[2].position, "impulses": np.arange(3.0)},
                           {"step": 207, "rng": rng_state})
    ck = read_checkpoint(p)
    assert ck.n_frames == 3
    assert set(ck.arrays) == {"position", "impulses"}
    np.testing.assert_array_equal(ck.arrays["position"], frames[2].position)
    np.testing.assert_array_equal(ck.arrays["impulses"], np.arange(3.0))
    assert ck.attrs == {"step": 207, "rng": rng_state}
    # the restored rng continues exactly
    g = np.random.default_rng()
    g.bit_generator.state = ck.attrs["rng"]
    assert g.random() == np.random.default_rng(5).random()
    # the trajectory itself is untouched by checkpoints
    assert read_trajectory(p).n_frames == 3


def test_checkpoint_first_slot_kept_types(tmp_path):
    d = make_diameter(2)
    p = tmp_path / "ck.h5"
    with TrajectoryWriter(p, DRUM, d) as w:
        w.write(make_frames(2, 1)[0])
        w.write_checkpoint({"pairs": np.arange(6).reshape(3, 2), "mask": np.array([True, False])},
                           {"step": 7, "flag": True, "cfg": {"a": [1, 2]}, "none": None, "vec": np.array([1.5, 2.5])})
    ck = read_checkpoint(p)
    assert ck.n_frames == 1
    assert ck.arrays["pairs"].dtype.kind == "i" and ck.arrays["pairs"].shape == (3, 2)
    np.testing.assert_array_equal(ck.arrays["mask"], [True, False])
    assert ck.attrs["flag"] is True and ck.attrs["cfg"] == {"a": [1, 2]} and ck.attrs["none"] is None
    np.testing.assert_array_equal(ck.attrs["vec"], [1.5, 2.5])
    with TrajectoryWriter(p, DRUM, d, append=True) as w:
        with pytest.raises(DrumflowError, match="name"):
            w.write_checkpoint({"a/b": np.zeros(2)})


def test_resume_from_checkpoint_with_truncate(tmp_path):
    """Crash after frame 4 with the checkpoint at frame 2: reopen, truncate, rewrite."""
    d = make_diameter(3)
    frames = make_frames(3, 6)
    p = tmp_path / "res.h5"
    with TrajectoryWriter(p, DRUM, d) as w:
        for k, fr in enumerate(frames[:5]):
            w.write(fr)
            if k == 2:
                w.write_checkpoint({"v": fr.velocity}, {"step": fr.step})
    ck = read_checkpoint(p)
    assert ck.n_frames == 3 and ck.attrs["step"] == frames[2].step
    with TrajectoryWriter(p, DRUM, d, append=True) as w:
        w.truncate(ck.n_frames)
        for fr in frames[3:]:
            w.write(fr)
        with pytest.raises(DrumflowError, match="cannot truncate"):
            w.truncate(10)
    run = read_trajectory(p)
    assert run.n_frames == 6
    for g, w_ in zip(run.frames(), frames):
        assert_frames_equal(g, w_)


# --------------------------------------------------------------------------- crash safety


def test_sigkill_midway_leaves_a_valid_file(tmp_path):
    p = tmp_path / "killed.h5"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("_kill_writer.py")), str(p), "300"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        reported = -1
        deadline = time.monotonic() + 60
        while reported < 12 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            reported = int(line)
        assert reported >= 12, proc.stderr.read()
        with pytest.raises(DrumflowError, match="open for writing by another process"):
            read_trajectory(p)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    run = read_trajectory(p)
    assert run.n_frames >= reported + 1  # every reported frame was flushed
    for k, fr in enumerate(run.frames()):
        assert fr.step == k and fr.time == 0.5 * k
        assert np.all(fr.position == k * 1e-4) and np.all(fr.velocity == 2.0 * k) and np.all(fr.angular_velocity == -k)
    ck = read_checkpoint(p)
    assert ck is not None and ck.attrs["step"] % 3 == 0 and ck.attrs["step"] >= reported - 3
    np.testing.assert_array_equal(ck.arrays["state"], float(ck.attrs["step"]))
    # the killed file can be resumed
    with TrajectoryWriter(p, Drum(radius=1.0), np.full(300, 1e-3), append=True) as w:
        n = w.n_frames
        w.write(Frame(n, 0.5 * n, np.zeros((300, 2)), np.zeros((300, 2)), np.zeros(300)))
    assert read_trajectory(p).n_frames == n + 1


def test_trailing_partial_frame_is_ignored(tmp_path):
    """Simulate a writer that grew some datasets for frame k but did not finish it."""
    frames = make_frames(4, 3)
    p = write_run(tmp_path / "part.h5", frames, make_diameter(4))
    with h5py.File(p, "r+") as f:
        f["particles/beads/position/value"].resize(4, axis=0)
        f["particles/beads/position/value"][3] = 1.0
    run = read_trajectory(p)
    assert run.n_frames == 3
    with h5py.File(p, "r+") as f:  # lengths consistent, but step/time still hold the fill values
        for name in ("velocity", "angular_velocity"):
            f[f"particles/beads/{name}/value"].resize(4, axis=0)
        f["particles/beads/position/step"].resize((4,))
        f["particles/beads/position/time"].resize((4,))
    assert read_trajectory(p).n_frames == 3
    assert [fr.step for fr in read_trajectory(p).frames()] == [fr.step for fr in frames]


# --------------------------------------------------------------------------- validation errors


def one_line_error(fn, *args, **kw) -> str:
    with pytest.raises(DrumflowError) as e:
        fn(*args, **kw)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_error_not_hdf5(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_text("hello")
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "not an HDF5 file" in msg
    msg = one_line_error(read_trajectory, tmp_path / "missing.h5")
    assert "missing.h5" in msg and "no such file" in msg


def test_error_not_h5md(tmp_path):
    p = tmp_path / "plain.h5"
    with h5py.File(p, "w") as f:
        f["x"] = np.zeros(3)
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "not an H5MD file" in msg and "/h5md" in msg


@pytest.mark.parametrize("victim", [
    "particles/beads/velocity/value",
    "particles/beads/position/step",
    "particles/beads/position/value",
    "particles/beads/diameter",
])
def test_error_missing_dataset_named(tmp_path, victim):
    p = write_run(tmp_path / "m.h5", make_frames(3, 2), make_diameter(3))
    with h5py.File(p, "r+") as f:
        del f[victim]
        if victim.endswith("position/step"):  # the hard links share it: remove every name
            del f["particles/beads/velocity/step"], f["particles/beads/angular_velocity/step"]
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "missing dataset" in msg and "/" + victim.rsplit("/", 2)[-2] in msg
    assert victim.rsplit("/", 1)[-1] in msg


def test_error_nan_positions_names_the_frame(tmp_path):
    p = write_run(tmp_path / "nan.h5", make_frames(3, 4), make_diameter(3))
    with h5py.File(p, "r+") as f:
        f["particles/beads/position/value"][2, 1, 0] = np.nan
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "NaN positions in frame 2" in msg and "step 207" in msg
    # without the scan, iteration still refuses the frame
    run = read_trajectory(p, validate=False)
    with pytest.raises(DrumflowError, match="NaN positions in frame 2"):
        list(run.frames())


def test_error_mismatched_shapes(tmp_path):
    p = write_run(tmp_path / "s.h5", make_frames(3, 5), make_diameter(3))
    with h5py.File(p, "r+") as f:
        f["particles/beads/velocity/value"].resize(2, axis=0)
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "mismatched frame counts" in msg and "velocity/value" in msg

    p2 = write_run(tmp_path / "d.h5", make_frames(3, 2), make_diameter(3))
    with h5py.File(p2, "r+") as f:
        del f["particles/beads/diameter"]
        f["particles/beads/diameter"] = np.full(4, 3e-3)
    msg = one_line_error(read_trajectory, p2)
    assert "diameter has 4 values" in msg and "N=3" in msg

    p3 = write_run(tmp_path / "v.h5", make_frames(3, 2), make_diameter(3))
    with h5py.File(p3, "r+") as f:
        del f["particles/beads/velocity/value"]
        f["particles/beads/velocity/value"] = np.zeros((2, 4, 2))
    msg = one_line_error(read_trajectory, p3)
    assert "velocity/value has shape (2, 4, 2)" in msg


def test_error_empty_trajectory(tmp_path):
    p = tmp_path / "empty.h5"
    TrajectoryWriter(p, DRUM, make_diameter(3)).close()
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "empty trajectory (0 frames)" in msg


def test_foreign_file_without_drum_needs_drum_argument(tmp_path):
    frames = make_frames(3, 2)
    p = write_run(tmp_path / "f.h5", frames, make_diameter(3))
    with h5py.File(p, "r+") as f:
        del f["parameters/drum"].attrs["omega"]
        del f["parameters/drum"].attrs["gravity"]
    msg = one_line_error(read_trajectory, p)
    assert str(p) in msg and "omega" in msg and "gravity" in msg and "radius" not in msg and "drum" in msg
    with h5py.File(p, "r+") as f:
        del f["parameters"]
    msg = one_line_error(read_trajectory, p)
    assert "/parameters/drum" in msg and "radius" in msg
    other = Drum(radius=0.3, omega=1.0)
    run = read_trajectory(p, drum=other)
    assert run.drum == other and run.config_json == "{}"
    assert_frames_equal(run.frame(1), frames[1])


def test_foreign_3d_h5md_with_scalar_step_and_units(tmp_path):
    """An H5MD file as another tool writes it: group 'all', 3D, fixed-interval step/time, mm units."""
    rng = np.random.default_rng(2)
    pos3 = rng.normal(size=(4, 5, 3))
    vel3 = rng.normal(size=(4, 5, 3))
    om3 = rng.normal(size=(4, 5, 3))
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/all")
        for name, v, unit in (("position", pos3, "mm"), ("velocity", vel3, "mm/s"), ("angular_velocity", om3, "rad/s")):
            gg = g.create_group(name)
            gg["value"] = v
            gg["value"].attrs["unit"] = unit
            gg["step"] = 10
            gg["step"].attrs["offset"] = 100
            gg["time"] = 0.25
            gg["time"].attrs["unit"] = "ms"
        g["diameter"] = np.full(5, 3.0)
        g["diameter"].attrs["unit"] = "mm"
    msg = one_line_error(read_trajectory, p, drum=DRUM)
    assert "plane=" in msg
    run = read_trajectory(p, drum=DRUM, plane="xz")
    assert list(run.steps) == [100, 110, 120, 130]
    np.testing.assert_allclose(run.times, [0.0, 0.25e-3, 0.5e-3, 0.75e-3])
    np.testing.assert_allclose(run.diameter, 3e-3)
    fr = run.frame(2)
    np.testing.assert_allclose(fr.position, pos3[2][:, [0, 2]] * 1e-3)
    np.testing.assert_allclose(fr.velocity, vel3[2][:, [0, 2]] * 1e-3)
    np.testing.assert_allclose(fr.angular_velocity, -om3[2][:, 1])  # xz plane: CCW = -omega_y
    fr = read_trajectory(p, drum=DRUM, plane="xy").frame(0)
    np.testing.assert_allclose(fr.angular_velocity, om3[0][:, 2])


def test_only_drumflow_errors_on_garbage(tmp_path):
    """Truncated and corrupted files never leak h5py/OSError exceptions."""
    good = write_run(tmp_path / "g.h5", make_frames(20, 5), make_diameter(20))
    raw = good.read_bytes()
    for i, cut in enumerate((100, len(raw) // 2, len(raw) - 50)):
        p = tmp_path / f"cut{i}.h5"
        p.write_bytes(raw[:cut])
        try:
            run = read_trajectory(p)
            list(run.frames())
        except DrumflowError as exc:
            assert str(p) in str(exc)
