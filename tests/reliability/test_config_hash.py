"""A changed configuration is never a finished run: trajectories and fields files carry the hash of
the configuration that made them; a rerun with another one is refused naming the differing keys, or
recomputed with --force; a file without a hash is unknown and refused too."""

from __future__ import annotations

import json

import h5py
import pytest

from drumflow import pipeline
from drumflow.cli import main
from drumflow.io import read_fields, read_run_config, read_trajectory
from drumflow.sim import load_config, with_overrides

from ._util import TINY, TINY_SWEEP, write


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err.strip().splitlines()


@pytest.fixture
def swept(tmp_path, capsys):
    cfg = write(tmp_path / "tiny.toml", TINY_SWEEP)
    out = tmp_path / "sw"
    argv = ["sweep", "--preset", "quick", "--config", cfg, "--rpm", "30", "--runs", "1", "--out", out]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    return argv, out, out / "rpm30" / "run00.h5", out / "fields_rpm30.nc"


@pytest.mark.parametrize("change, key, old, new", [
    (["--dt", "0.0025"], "solver.dt", "0.002", "0.0025"),
    (["--frames", "10"], "protocol.frames", "15", "10"),
    ("materials.friction_bead", "materials.friction_bead", "0.4", "0.6"),
])
def test_a_sweep_rerun_with_another_config_is_refused_naming_the_key(swept, change, key, old, new, tmp_path, capsys):
    argv, out, member, nc = swept
    if isinstance(change, str):  # through the TOML file
        cfg = write(tmp_path / "other.toml", TINY_SWEEP + "[materials]\nfriction_bead = 0.6\n")
        argv = [cfg if a == argv[4] else a for a in argv]
        change = []
    before = member.read_bytes(), nc.read_bytes()
    code, _, err = run([*argv, *change], capsys)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("drumflow sweep: error: sweep: ") and str(member) in err[0]
    assert f"{key} = {old} there, {new} now" in err[0] and "--force" in err[0]
    assert (member.read_bytes(), nc.read_bytes()) == before  # nothing was touched

    code, outp, err = run([*argv, *change, "--force"], capsys)  # recomputed
    assert code == 0, err
    assert json.loads(outp)["members"][0]["status"] == "simulated"
    cfg = with_overrides(load_config(argv[4], preset_name="quick"), **{"drum.rpm": 30.0, "seed": 0})
    if change == ["--dt", "0.0025"]:
        cfg = with_overrides(cfg, **{"solver.dt": 0.0025})
    elif change == ["--frames", "10"]:
        cfg = with_overrides(cfg, **{"protocol.frames": 10})
    assert read_trajectory(member).config_hash == pipeline.sim_config_hash(cfg)
    assert read_trajectory(member).n_frames == cfg.protocol.frames
    fields, _ = read_fields(nc)
    assert fields.attrs["member_config_hashes"] == [pipeline.sim_config_hash(cfg)]


def test_the_thread_count_is_not_a_change(swept, capsys):
    argv, out, member, nc = swept
    before = member.read_bytes(), nc.read_bytes()
    code, outp, err = run([*argv, "--threads", "1"], capsys)
    assert code == 0, err
    assert json.loads(outp)["members"][0]["status"] == "complete (kept)"
    assert (member.read_bytes(), nc.read_bytes()) == before


def test_a_member_without_a_hash_is_unknown(swept, capsys):
    argv, out, member, nc = swept
    with h5py.File(member, "r+") as f:  # as written before drumflow stored one
        del f["parameters/drum"].attrs["config_hash"]
    code, _, err = run(argv, capsys)
    assert code == 2 and len(err) == 1 and "has no config_hash" in err[0] and "--force" in err[0], err
    assert read_run_config(member)[1] is None
    code, _, err = run([*argv, "--force"], capsys)
    assert code == 0, err
    assert read_run_config(member)[1] is not None


def test_a_fields_file_of_other_options_or_members_is_recomputed(swept, capsys):
    argv, out, member, nc = swept
    fields, _ = read_fields(nc)
    assert fields.attrs["config_hash"] == pipeline.fields_config_hash(
        fields.attrs["analysis_options"], pipeline._closure_dict(None), fields.attrs["member_config_hashes"])
    with h5py.File(nc, "r+") as f:  # a fields file that says it came from something else
        f.attrs["config_hash"] = "0" * 64
    code, _, err = run(argv, capsys)
    assert code == 0, err
    assert pipeline.stored_fields_hash(nc) == fields.attrs["config_hash"]  # recomputed, not kept
    # drumflow closure with other options: the hash follows the options
    code, _, err = run(["closure", nc, "--out", out / "other.nc", "--bins", "20"], capsys)
    assert code == 0, err
    other = pipeline.stored_fields_hash(out / "other.nc")
    assert other not in (None, fields.attrs["config_hash"])
    assert other == pipeline.fields_config_hash(fields.attrs["analysis_options"],
                                                pipeline._closure_dict({"n_bins": 20}),
                                                fields.attrs["member_config_hashes"])


def test_simulate_resume_refuses_another_config_and_continues_its_own(tmp_path, capsys):
    cfg = write(tmp_path / "tiny.toml", TINY)
    out = tmp_path / "r.h5"
    code, _, err = run(["simulate", "--config", cfg, "--frames", "3", "--out", out, "--no-progress"], capsys)
    assert code == 0, err
    code, _, err = run(["simulate", "--config", cfg, "--resume", "--out", out, "--no-progress"], capsys)
    assert code == 2 and len(err) == 1 and "protocol.frames = 3 there, 25 now" in err[0], err
    code, _, err = run(["simulate", "--resume", "--out", out, "--no-progress"], capsys)  # its own config
    assert code == 0 and "already complete" in err[0], err
    code, _, err = run(["simulate", "--config", cfg, "--frames", "3", "--threads", "1", "--resume", "--out", out,
                        "--no-progress"], capsys)
    assert code == 0 and "already complete" in err[0], err


def test_the_hash_ignores_threads_and_int_for_float_only():
    cfg = load_config(preset_name="quick")
    h = pipeline.sim_config_hash(cfg)
    assert pipeline.sim_config_hash(with_overrides(cfg, **{"solver.threads": 2})) == h
    assert pipeline.sim_config_hash(with_overrides(cfg, **{"drum.rpm": 6})) == h  # 6 == 6.0 rpm
    for key, value in (("solver.dt", 9e-4), ("solver.domains", 1), ("seed", 1), ("materials.friction_wall", 0.9),
                       ("protocol.frames", 99), ("beads.count", 1399)):
        assert pipeline.sim_config_hash(with_overrides(cfg, **{key: value})) != h, key
    assert pipeline.config_differences(cfg, with_overrides(cfg, **{"solver.dt": 9e-4, "solver.threads": 2})) == \
        "solver.dt = 0.001 there, 0.0009 now"
