"""The command line, run as a subprocess, on damaged inputs and mistaken arguments.

Every case must end with exit status 2 and exactly one line on standard error
(``drumflow VERB: error: ...``), never a traceback; a mutation that leaves the input
valid may succeed (exit 0, and then its output is readable).  The inputs are real ones
(a simulated trajectory, its fields file, the LAMMPS drum dump and CSV of tests/data),
bit-flipped and truncated with a seeded generator, plus the known leaks of issue 12 as
fixed cases.  The default suite runs a few dozen cases (about 30 s on 2 cores); the
slow one (-m slow) hundreds.
"""

from __future__ import annotations

import gzip
import shutil
import socket
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pytest

from drumflow import pipeline
from drumflow.io import read_fields, read_trajectory
from drumflow.sim import load_config

from ._util import DRUMFLOW, REPO, TINY, env, write

DATA = Path(__file__).resolve().parents[1] / "data" / "lammps_drum"
LAMMPS_FLAGS = ["--format", "lammps", "--plane", "xy", "--timestep", "7.9e-05", "--drum-radius", "0.1",
                "--rpm", "15"]
CSV_FLAGS = ["--format", "csv", "--units", "mm", "--drum-radius", "0.1", "--rpm", "15", "--columns",
             "frame=snapshot,time=t_s,id=particle,x=x_mm,z=y_mm,vx=u_mm_s,vz=v_mm_s,diameter=d_mm,omega=spin_rad_s"]
SEED = 12


@dataclass
class Case:
    name: str
    argv: list
    expect_error: bool = True  # False: a mutation that may leave the input valid (exit 0 allowed)
    words: tuple = ()          # what the one-line message must contain
    output: Path | None = None
    result: subprocess.CompletedProcess | None = field(default=None, repr=False)
    seconds: float = 0.0


def _run(case: Case) -> Case:
    t = time.monotonic()
    case.result = subprocess.run([*DRUMFLOW, *map(str, case.argv)], capture_output=True, text=True, timeout=120,
                                 env=env(), cwd=REPO)
    case.seconds = time.monotonic() - t
    return case


def run_all(cases: list[Case], workers: int = 3) -> list[Case]:
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(_run, cases))


def check(case: Case) -> str | None:
    """None when the case behaved, else what went wrong."""
    p = case.result
    err = p.stderr.strip().splitlines()
    verb = next(a for a in case.argv if not str(a).startswith("-"))
    if "Traceback" in p.stderr or p.returncode not in (0, 2):
        return f"{case.name}: exit {p.returncode}: {p.stderr[-1500:]}"
    if p.returncode == 0:
        if case.expect_error:
            return f"{case.name}: accepted (exit 0), expected a one-line error"
        if case.output is not None and case.output.suffix == ".h5":
            read_trajectory(case.output)  # what was accepted is readable
        elif case.output is not None and case.output.suffix == ".nc":
            read_fields(case.output)
        return None
    if len(err) != 1 or not err[0].startswith(f"drumflow {verb}: error: "):
        return f"{case.name}: stderr is not one 'drumflow {verb}: error:' line: {err[:5]}"
    missing = [w for w in case.words if w not in err[0]]
    if missing:
        return f"{case.name}: message lacks {missing}: {err[0]}"
    return None


def assert_all_behave(cases: list[Case]) -> None:
    problems = [m for m in (check(c) for c in run_all(cases)) if m]
    assert not problems, "\n".join(problems)


# --------------------------------------------------------------------------- inputs


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A real trajectory (the tiny drum), its fields file, the LAMMPS dump and the CSV (gzipped and plain)."""
    d = tmp_path_factory.mktemp("fuzz-inputs")
    cfg = load_config(write(d / "tiny.toml", TINY))
    run = d / "run.h5"
    pipeline.simulate_to_file(cfg, run, log=lambda m: None)
    nc = d / "fields.nc"
    pipeline.analyze_files([run], nc, log=lambda m: None)
    csv = d / "drum.csv"
    csv.write_bytes(gzip.decompress((DATA / "drum.csv.gz").read_bytes()))
    return {"h5md": run, "netcdf": nc, "dump": DATA / "drum.dump.gz", "csvgz": DATA / "drum.csv.gz", "csv": csv}


def _verb(kind: str, src: Path, tmp: Path, k: int) -> tuple[list, Path]:
    """The command reading a mutant, and its --out."""
    out = tmp / f"{kind}-out{k}"
    if kind == "h5md":
        argv = [["analyze", src, "--out", out.with_suffix(".nc"), "--no-progress"],
                ["import", src, "--format", "h5md", "--out", out.with_suffix(".h5")],
                ["export-vtk", src, "--out", out]][k % 3]
    elif kind == "netcdf":
        argv = [["closure", src, "--out", out.with_suffix(".nc"), "--no-2d"],
                ["export-vtk", src, "--out", out]][k % 2]
    elif kind == "dump":
        argv = ["import", src, *LAMMPS_FLAGS, "--out", out.with_suffix(".h5")]
    else:
        argv = ["import", src, *CSV_FLAGS, "--out", out.with_suffix(".h5")]
    return argv, argv[argv.index("--out") + 1]


def _mutants(inputs, tmp: Path, per_kind: int, seed: int) -> list[Case]:
    """Per input kind: truncations (always an error) and bit flips (in the header, or anywhere)."""
    rng = np.random.default_rng(seed)
    cases = []
    for kind, src in inputs.items():
        raw = src.read_bytes()
        suffix = "".join(src.suffixes)
        for k in range(per_kind):
            how = "truncate" if k % 2 == 0 else ("flip-head", "flip-any")[int(rng.integers(2))]
            data = bytearray(raw)
            if how == "truncate":
                cut = int(rng.integers(1, len(raw) - 1))
                data = data[:cut]
                what = f"cut at {cut} of {len(raw)}"
            else:
                span = min(len(raw), 4096) if how == "flip-head" else len(raw)
                bits = rng.integers(0, span * 8, size=int(rng.integers(1, 9)))
                for b in bits:
                    data[b // 8] ^= 1 << (b % 8)
                what = f"bits {sorted(int(b) for b in bits)}"
            p = tmp / f"{kind}-{k}{suffix}"
            p.write_bytes(bytes(data))
            argv, output = _verb(kind, p, tmp, k)
            # a truncated binary or gzip file is always refused; text cut at a row, or a flip, may stay valid
            must_fail = how == "truncate" and kind in ("h5md", "netcdf", "dump", "csvgz")
            cases.append(Case(f"{kind} {how} ({what}) -> {argv[0]}", argv, must_fail, output=output))
    return cases


def test_damaged_inputs_are_one_line_errors(inputs, tmp_path):
    cases = _mutants(inputs, tmp_path, per_kind=2, seed=SEED)
    assert_all_behave(cases)


@pytest.mark.slow
def test_damaged_inputs_are_one_line_errors_many(inputs, tmp_path):
    cases = []
    for seed in range(SEED + 1, SEED + 6):
        d = tmp_path / f"seed{seed}"
        d.mkdir()
        cases += _mutants(inputs, d, per_kind=12, seed=seed)
    assert_all_behave(cases)  # 300 cases


# --------------------------------------------------------------------------- the known leaks, as fixed cases


def _h5_copy(src: Path, dst: Path, edit) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def _damaged_header(src: Path, dst: Path, name: str) -> Path:
    """A copy of ``src`` whose object ``name`` has a bad header version: h5py then raises the HDF5
    failure to open it as a KeyError (found by the bit-flip fuzzing of a trajectory)."""
    with h5py.File(src, "r") as f:
        addr = h5py.h5o.get_info(f[name].id).addr
    raw = bytearray(src.read_bytes())
    raw[addr] ^= 0x40  # version 1 -> 65
    dst.write_bytes(bytes(raw))
    return dst


def _set(name, index, value):
    def edit(f):
        ds = f[name]
        a = ds[()]
        a[index] = value
        ds[...] = a
    return edit


def _csv_edit(src: Path, dst: Path, row: int, column: int, value: str) -> Path:
    lines = src.read_text().splitlines()
    body = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")][1:]  # data rows
    cells = lines[body[row]].split(",")
    cells[column] = value
    lines[body[row]] = ",".join(cells)
    dst.write_text("\n".join(lines) + "\n")
    return dst


def _dump_edit(src: Path, dst: Path, frame: int, row: int, column: int, value: str) -> tuple[Path, int]:
    """A copy of a gzipped LAMMPS dump with one value replaced; (path, its line number)."""
    lines = gzip.decompress(src.read_bytes()).decode().splitlines()
    i = [k for k, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")][frame] + 1 + row
    cells = lines[i].split()
    cells[column] = value
    lines[i] = " ".join(cells)
    dst.write_text("\n".join(lines) + "\n")
    return dst, i + 1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_known_leaks_and_refusals(inputs, tmp_path):
    run, csv = inputs["h5md"], inputs["csv"]
    P = "particles/beads"
    n = read_trajectory(run).n_frames
    cut = tmp_path / "cut.dump.gz"
    cut.write_bytes(inputs["dump"].read_bytes()[:60000])
    cutcsv = tmp_path / "cut.csv.gz"
    cutcsv.write_bytes(inputs["csvgz"].read_bytes()[:50000])
    toml = write(tmp_path / "preset.toml", "preset = [1]\n")
    infdump, line = _dump_edit(inputs["dump"], tmp_path / "inf.dump", 5, 7, 2, "inf")
    cases = [
        Case("truncated .gz dump", ["import", cut, *LAMMPS_FLAGS, "--out", tmp_path / "a.h5"],
             words=("cut.dump.gz", "is corrupt", "gzip", "truncated")),
        Case("truncated .gz csv", ["import", cutcsv, *CSV_FLAGS, "--out", tmp_path / "b.h5"],
             words=("cut.csv.gz", "is corrupt", "truncated")),
        Case("inf in a dump", ["import", infdump, *LAMMPS_FLAGS, "--out", tmp_path / "m.h5"],
             words=(f"inf.dump:{line}: column 3 ('x'): inf is not finite",)),
        Case("preset = [1]", ["config", "--config", toml], words=("preset.toml", "preset = [1]", "quick")),
        Case("inf position", ["analyze", _h5_copy(run, tmp_path / "inf.h5", _set(f"{P}/position/value", (n - 1, 3, 0),
                                                                                np.inf)),
                              "--out", tmp_path / "c.nc"], words=("inf.h5", "inf positions in frame", )),
        Case("NaN velocity", ["analyze", _h5_copy(run, tmp_path / "nan.h5", _set(f"{P}/velocity/value", (1, 0, 1),
                                                                                 np.nan)),
                              "--out", tmp_path / "e.nc"], words=("NaN velocities in frame 1",)),
        Case("negative diameter", ["analyze", _h5_copy(run, tmp_path / "neg.h5", _set(f"{P}/diameter", 7, -1e-3)),
                                   "--out", tmp_path / "f.nc"], words=("diameter of bead 7 is -0.001 m", "(0, inf)")),
        Case("duplicate ids", ["analyze", _h5_copy(run, tmp_path / "dup.h5",
                                                   lambda f: f.create_dataset(f"{P}/id", data=np.r_[np.arange(59), 5])),
                               "--out", tmp_path / "g.nc"], words=("id 5 appears twice", "beads 5 and 59")),
        Case("bead outside the drum", ["analyze", _h5_copy(run, tmp_path / "out.h5",
                                                           _set(f"{P}/position/value", (4, 11, 0), 0.2)),
                                       "--out", tmp_path / "h.nc"],
             words=("bead 11 lies outside the drum in frame 4", "radius 0.025 m")),
        Case("fields file with a damaged JSON attribute",
             ["export-vtk", _h5_copy(inputs["netcdf"], tmp_path / "json.nc",
                                     lambda f: f.attrs.modify("analysis_options", "{,}")), "--out", tmp_path / "vj"],
             words=("json.nc", "attribute analysis_options is not valid JSON")),
        Case("csv inf", ["import", _csv_edit(csv, tmp_path / "inf.csv", 3, 3, "inf"), *CSV_FLAGS,
                         "--out", tmp_path / "i.h5"], words=("inf.csv:", "'inf'", "not finite")),
        Case("csv negative diameter", ["import", _csv_edit(csv, tmp_path / "neg.csv", 2, 7, "-7.0"), *CSV_FLAGS,
                                       "--out", tmp_path / "j.h5"], words=("neg.csv:", "must be positive")),
        Case("csv duplicate id", ["import", _csv_edit(csv, tmp_path / "dup.csv", 1, 2, "1"), *CSV_FLAGS,
                                  "--out", tmp_path / "k.h5"], words=("dup.csv:", "id 1 appears twice")),
        Case("csv bead leaves the drum", ["import", _csv_edit(csv, tmp_path / "far.csv", 600, 3, "500.0"),
                                          *CSV_FLAGS, "--out", tmp_path / "l.h5"],
             words=("far.csv:", "outside the drum")),
        Case("damaged group header, import", ["import", _damaged_header(run, tmp_path / "hdr.h5", f"{P}/position"),
                                              "--format", "h5md", "--out", tmp_path / "n.h5"],
             words=("hdr.h5", "is corrupt", "bad object header version")),
        Case("damaged group header, analyze", ["analyze", tmp_path / "hdr.h5", "--out", tmp_path / "o.nc"],
             words=("hdr.h5", "is corrupt", "bad object header version")),
        Case("trajectory with a damaged config attribute",
             ["analyze", _h5_copy(run, tmp_path / "cfg.h5",
                                  lambda f: f["parameters/drum"].attrs.modify("config", "{,}")),
              "--out", tmp_path / "p.nc", "--no-progress"], words=("cfg.h5", "attribute config is not valid JSON")),
        Case("scheduler where nothing listens", ["sweep", "--preset", "quick", "--rpm", "6", "--out", tmp_path / "sw",
                                                 "--scheduler", f"tcp://127.0.0.1:{_free_port()}"],
             words=("--scheduler tcp://127.0.0.1:", "cannot connect within 10 s")),
    ]
    done = run_all(cases)
    problems = [m for m in map(check, done) if m]
    assert not problems, "\n".join(problems)
    sched = done[-1]
    assert sched.seconds < 40, sched.seconds
    for c in done:  # nothing half-written under an output's name
        outs = [a for a in c.argv if isinstance(a, Path) and a.suffix in (".h5", ".nc") and a.parent == tmp_path
                and a.name in ("a.h5", "b.h5", "c.nc", "i.h5", "j.h5", "k.h5", "l.h5", "m.h5", "n.h5", "o.nc", "p.nc")]
        assert not any(o.exists() for o in outs), c.name
    assert read_fields(inputs["netcdf"])[1] is not None


ARGPARSE_MISTAKES = [
    ["simulate", "--rpm", "fast", "--out", "x.h5"],       # not a number
    ["simulate", "--frames", "1.5", "--out", "x.h5"],     # not an integer
    ["simulate", "--preset", "quick"],                    # a required option missing
    ["import", "x.dump", "--format", "gromacs", "--out", "x.h5"],  # not a choice
    ["report", "f.nc", "--out", "d", "--colour"],         # an unknown option
    [],                                                   # no verb
]


def test_argparse_mistakes_are_one_line(tmp_path):
    cases = [Case(f"argv {argv}", argv, words=("(see drumflow",)) for argv in ARGPARSE_MISTAKES]
    for c in run_all(cases):
        p = c.result
        err = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(err) == 1 and "Traceback" not in p.stderr, (c.name, p.stderr)
        assert err[0].startswith("drumflow") and ": error: " in err[0] and "--help)" in err[0], (c.name, err)
