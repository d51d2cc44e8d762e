"""The command line: thin over the API; user mistakes are one line on stderr, exit status 2."""

import subprocess
import sys

import pytest

from drumflow.cli import _parser, main


def run_main(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--preset", "quick", "--dt", "-1", "--out", "{tmp}/r.h5"], ["solver.dt", "-1", "(0, 0.1]"]),
    (["simulate", "--preset", "quick", "--seed", "-3", "--out", "{tmp}/r.h5"], ["seed", "-3"]),
    (["simulate", "--config", "{tmp}/missing.toml", "--out", "{tmp}/r.h5"], ["missing.toml"]),
    (["analyze", "{tmp}/missing.h5", "--out", "{tmp}/f.nc"], ["missing.h5"]),
    (["analyze", "{tmp}/notes.txt", "--out", "{tmp}/f.nc"], ["notes.txt"]),
    (["report", "{tmp}/notes.txt", "--out", "{tmp}/rep"], ["notes.txt"]),
    (["export-vtk", "{tmp}/notes.txt", "--out", "{tmp}/vtk"], ["notes.txt"]),
    (["import", "{tmp}/notes.txt", "--format", "csv", "--out", "{tmp}/r.h5"], ["--drum-radius"]),
])
def test_mistakes_are_one_line_errors(argv, words, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not a trajectory\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, err = run_main(argv, capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"drumflow {argv[0]}: error:")
    for w in words:
        assert w in err[0]


def test_existing_output_refused_without_force(tmp_path, capsys):
    out = tmp_path / "r.h5"
    out.write_bytes(b"keep me")
    code, err = run_main(["simulate", "--preset", "quick", "--out", str(out)], capsys)
    assert code == 2 and "--force" in err[0]
    assert out.read_bytes() == b"keep me"


def test_sweep_takes_several_speeds():
    args = _parser().parse_args(["sweep", "--preset", "paper", "--rpm", "2", "4", "5", "6", "10", "15",
                                 "--runs", "20", "--out", "d", "--workers", "2"])
    assert args.speeds == [2, 4, 5, 6, 10, 15] and args.runs == 20 and args.workers == 2


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "drumflow.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for verb in ("simulate", "analyze", "report", "sweep", "reproduce", "import", "export-vtk"):
        assert verb in out.stdout


def test_every_verb_of_the_parser_has_its_runner_and_no_other():
    """The dispatch table and the parser name the same verbs (a verb added to one only fails here)."""
    import argparse

    from drumflow.cli import VERBS, _parser

    (sub,) = [a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(sub.choices) == set(VERBS)
