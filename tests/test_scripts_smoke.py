"""Smoke tests of benchmarks/, studies/ and tools/: the scripts that call drumflow's private kernels
and functions still run against them, so that a changed signature fails here, not in a study.

Every script answers --help and finds the drumflow names it imports (private ones included).
The scripts that rebuild one solver step from a cached flowing state (drumflow.sim.step_problem)
run their cheapest path on a tiny cached drum made by benchmarks/bench_sim.py, and the
convergence studies' shared run (studies/_shared/convergence.py) runs on the reference regression's
tiny drum.  The other scripts have tests of their own (tests/studies, tests/reliability,
tests/docs).  Scripts are loaded from their files: they import the installed drumflow, never
each other; the helpers the studies and the tools share, in studies/_shared/ and tools/_shared/,
they load from their files too (no sys.path edit).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
import math
import os
import re
import sys
from pathlib import Path
from types import ModuleType
from unittest import mock

import numba
import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for d in ("benchmarks", "studies", "tools") for p in (REPO / d).glob("*.py"))
SHARED = sorted(p for d in ("studies", "tools") for p in (REPO / d / "_shared").glob("*.py"))  # helpers, not scripts


def _load(path: Path):
    """The script at ``path`` as a module (its ``__main__`` block not run), registered in sys.modules
    under a name of its own (dataclasses and numba's cache look it up there)."""
    name = f"smoke_{path.parent.name}_{path.stem}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        with mock.patch.dict(os.environ):  # a script may set thread variables on import: not for this process
            spec.loader.exec_module(mod)
    return sys.modules[name]


def _drumflow_names(path: Path) -> set[tuple[str, str]]:
    """(module, name) of every drumflow name the script uses: ``from drumflow.X import name`` and,
    for a module imported so (``from drumflow.sim import _nlgs``), each ``_nlgs.NAME`` it reads."""
    tree = ast.parse(path.read_text())
    names, modules = set(), {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "drumflow":
            for alias in node.names:
                names.add((node.module, alias.name))
                if isinstance(getattr(importlib.import_module(node.module), alias.name, None), ModuleType):
                    modules[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules:
            names.add((modules[node.value.id], node.attr))
    return names


def _exists(module: str, name: str) -> bool:
    """``from module import name`` would work (a name of the module, or a submodule)."""
    if hasattr(importlib.import_module(module), name):
        return True
    return importlib.util.find_spec(module).submodule_search_locations is not None and \
        importlib.util.find_spec(f"{module}.{name}") is not None


def test_there_are_scripts_in_each_folder():
    assert {p.parent.name for p in SCRIPTS} == {"benchmarks", "studies", "tools"}
    assert not (REPO / "scripts").exists(), "scripts/ was split into benchmarks/, studies/ and tools/"


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_script_answers_help_and_finds_its_drumflow_names(path, capsys):
    for module, name in sorted(_drumflow_names(path)):
        assert _exists(module, name), f"{path.name}: {module}.{name} is gone"
    with pytest.raises(SystemExit) as exc:
        _load(path).main(["--help"])
    assert exc.value.code == 0
    assert "usage:" in capsys.readouterr().out


@pytest.mark.parametrize("path", SHARED, ids=lambda p: f"{p.parent.parent.name}/_shared/{p.name}")
def test_the_scripts_shared_helpers_find_their_drumflow_names(path):
    for module, name in sorted(_drumflow_names(path)):
        assert _exists(module, name), f"{path.name}: {module}.{name} is gone"


def test_no_script_or_helper_edits_sys_path():
    for path in (*SCRIPTS, *SHARED):
        assert not re.search(r"sys\.path\s*(\.|\[|\+?=)", path.read_text()), path


@pytest.fixture
def numba_threads():
    """The scripts set numba's thread count: restored for the rest of the suite."""
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)


def _script(folder: str, name: str):
    return _load(REPO / folder / f"{name}.py")


@pytest.fixture(scope="module")
def state(tmp_path_factory):
    """A tiny cached flowing state: the quick drum scaled to 126 beads in a 6 cm drum, dt 2 ms, settled
    for 0.2 s and turned 0.01 turn (benchmarks/bench_sim.py, which times 3 steps on it with the phase
    profile)."""
    d = tmp_path_factory.mktemp("flow")
    n = numba.get_num_threads()
    tiny = ["--set", "solver.dt=0.002", "--set", "solver.tolerance=0.01", "--set", "protocol.settle_time=0.2"]
    try:
        assert _script("benchmarks", "bench_sim").main(
            ["--preset", "quick", "--scale", "0.3", *tiny, "--spinup-turns", "0.01", "--warmup", "2", "--steps",
             "3", "--threads", "1", "--profile", "--cache", str(d / "cache"), "--json", str(d / "bench.json")]) == 0
    finally:
        numba.set_num_threads(n)
    bench = json.loads((d / "bench.json").read_text())
    assert bench["beads"] == 126 and bench["timed_steps"] == 3 and "nlgs" in bench["profile_ms_per_step"]
    assert bench["dt_s"] == 0.002 and bench["set"]["protocol.settle_time"] == 0.2
    (path,) = (d / "cache").glob("flow_126_*.npz")
    return str(path)


def _json_lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_cached_step_studies(state, tmp_path, capsys):
    out = tmp_path / "trace.json"
    assert _script("studies", "criterion_trace").main([state, "--sweeps", "3", "--json", str(out)]) == 0
    assert [r[0] for r in json.loads(out.read_text())["rows"]] == [1, 2, 3]
    assert _script("studies", "sweep_order_study").main([state, "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["domains"], r["interleave"]) for r in rows] == [(1, 1), (1, 4), (2, 1), (2, 4), (4, 1), (4, 4)]
    assert _script("studies", "warm_start_study").main([state, "--json", str(out)]) == 0
    assert [r["alpha"] for r in json.loads(out.read_text())["rows"]] == [0.0, 0.5, 1.0, None]
    assert _script("studies", "acceleration_study").main([state, "--tolerances", "1e-3", "--reference-sweeps", "50",
                                                          "--json", str(out)]) == 0
    (study,) = json.loads(out.read_text())
    assert [r["acceleration"] for r in study["rows"]] == ["none", "anderson"]
    assert _script("studies", "apgd_study").main([state, "--iterations", "20", "--every", "10",
                                                  "--reference-sweeps", "50", "--json", str(out)]) == 0
    study = json.loads(out.read_text())
    assert [s["scheme"] for s in study["schemes"]][:3] == ["Gauss-Seidel, plain", "Gauss-Seidel, extrapolated",
                                                           "projected Jacobi"]
    capsys.readouterr()


def test_contact_problem_is_the_sweeps_problem(state):
    """step_problem.ContactProblem (the vectorised Delassus halves the Jacobi-type studies use) against the
    solver's sweeps on the same step: the velocities of the sweeps' converged impulses are the sweeps'
    velocities (the impulses' action on the bodies is linear: to rounding), and those impulses are a fixed
    point of its projected step (the same contact law: to the sweeps' convergence)."""
    import numpy as np

    from drumflow.sim import _nlgs
    from drumflow.sim.step_problem import ContactProblem, one_step_problem, serial_sweeps

    ci, cj, C0, V0, rb, im, iI, _ = one_step_problem(state)
    prob = ContactProblem(ci, cj, C0, V0, rb, im, iI)
    C, V = C0.copy(), V0.copy()
    _, norm = serial_sweeps(ci, cj, C, V, rb, im, iI, 1e-11, 200_000)
    assert norm <= 1e-11
    P = np.stack([C[:, _nlgs.PN], C[:, _nlgs.PT]], axis=1)
    assert np.abs(prob.velocities(P) - V).max() <= 1e-12 * np.abs(V).max()
    step = prob.projected_step(P, 1.0)
    assert np.abs(step - P).max() <= 1e-9 * np.abs(P).max()
    wrong = P.copy()
    wrong[:, 1] *= -1.0  # the tangential impulses reversed: no longer a fixed point
    assert np.abs(prob.projected_step(wrong, 1.0) - wrong).max() > 1e-3 * np.abs(P).max()


def test_cached_step_benchmarks(state, capsys, numba_threads):
    assert _script("benchmarks", "step_phases").main([state, "--threads", "1", "--repeat", "1"]) == 0
    (phases,) = _json_lines(capsys.readouterr().out)
    assert phases["beads"] == 126 and "assemble" in phases["ms_median_best"]
    assert _script("benchmarks", "sweep_kernel").main([state, "--sweeps", "2", "--repeat", "1"]) == 0
    kernel = _json_lines(capsys.readouterr().out)
    assert [k["interleave"] for k in kernel] == [1, 4] and kernel[0]["ns_per_update_median"] > 0
    assert _script("benchmarks", "jacobi_kernel").main([state, "--iterations", "2", "--threads", "1",
                                                        "--repeat", "1"]) == 0
    jacobi = _json_lines(capsys.readouterr().out)
    assert [k["kernel"] for k in jacobi] == ["apgd", "gauss-seidel plain", "gauss-seidel extrapolated"]
    assert _script("benchmarks", "time_from_cache").main(
        [state, "--steps", "3", "--warmup", "1", "--domains", "2", "--interleave", "4", "--profile"]) == 0
    (timed,) = _json_lines(capsys.readouterr().out)
    assert timed["interleave"] == 4 and "nlgs" in timed["profile_ms_per_step_last_run"]
    assert _script("benchmarks", "time_from_cache").main(
        [state, "--steps", "3", "--warmup", "1", "--domains", "2", "--interleave", "4", "--lanes", "4"]) == 0
    (timed,) = _json_lines(capsys.readouterr().out)
    assert timed["lanes"] == 4 and timed["sweeps"] > 0
    assert _script("benchmarks", "packet_sweep").main([state, "--sweeps", "2", "--repeat", "1",
                                                       "--working-set", "3"]) == 0
    packets, subset = _json_lines(capsys.readouterr().out)
    assert packets["packets"] > 0 and packets["packets_ns_per_update"] > 0
    assert subset["packets"] == 3 and subset["ns_per_update"] > 0 and subset["table_kB"] > 0


def test_sitting_passes_every_setting_and_splits_by_placement(state, tmp_path, capsys):
    """benchmarks/sitting.py on this source tree: each cell runs with its own settings, not the cached
    state's (the state was run with interleave 4, the extrapolation and lanes 4), and --split-us
    records a parallel region's cost around each run and gives the table per placement."""
    out = tmp_path / "sitting.jsonl"
    assert _script("benchmarks", "sitting").main(
        [state, "--trees", str(REPO), "--cells", "1,1,1", "1,1,4,anderson,4", "--rounds", "1", "--repeat", "1",
         "--steps", "2", "--warmup", "1", "--out", str(out), "--split-us", "1e9", "--probe"]) == 0
    rows = _json_lines(out.read_text())
    assert [(r["interleave"], r["acceleration"], r["lanes"]) for r in rows] == [(1, "none", 1), (4, "anderson", 4)]
    assert all(r["region_us_before"] > 0 and r["region_us_after"] > 0 for r in rows)
    assert all(r["machine_two_over_one_before"] > 0 and r["machine_two_over_one_after"] > 0 for r in rows)
    text = capsys.readouterr().out
    assert "(the two cores near)" in text and "(the two cores apart)" in text
    assert "machine's 2 threads / 1" in text


def test_sitting_splits_the_runs_by_the_cost_of_a_region_around_them():
    by_placement = _script("benchmarks", "sitting").by_placement
    rows = [{"region_us_before": b, "region_us_after": a, "n": k}
            for k, (b, a) in enumerate([(0.8, 0.9), (2.2, 2.1), (0.8, 2.3), (2.4, 0.9), (1.5, 1.6)])]
    near, apart = by_placement({"cell": rows}, 1.5)
    assert [r["n"] for r in near["cell"]] == [0] and [r["n"] for r in apart["cell"]] == [1, 4]


def test_domain_balance(state, capsys, numba_threads):
    assert _script("benchmarks", "domain_balance").main([state, "--threads", "1", "--sweeps", "3", "--repeat", "1",
                                                         "--swap"]) == 0
    (row,) = _json_lines(capsys.readouterr().out)
    assert row["domains"] == 2 and row["swap"] and len(row["domain_kcycles"]) == 2
    assert sum(row["contacts"]) > 0 and row["slowest_over_mean"] >= 1.0
    assert _script("benchmarks", "domain_balance").main([state, "--threads", "1", "--sweeps", "3", "--repeat", "1",
                                                         "--packets", "5"]) == 0
    (row,) = _json_lines(capsys.readouterr().out)
    assert row["packets_per_domain"] == [5, 5]


def test_claimed_domains(state, capsys, numba_threads):
    """The prototype's claimed and two-ended sweeps give the one-thread velocities bit for bit."""
    assert _script("benchmarks", "claimed_domains").main([state, "--domains", "4", "--threads", "1", "--sweeps", "2",
                                                          "--rounds", "1", "--min-stretch", "4"]) == 0
    sizes, two, timed = _json_lines(capsys.readouterr().out)
    assert sizes["bit_for_bit_against_one_thread"] and two["two_ended_bit_for_bit_against_one_thread"]
    assert sizes["contacts_in_domains"] > 0 and timed["claimed_4_us_per_sweep"] > 0


def test_thread_probe(capsys, numba_threads):
    assert _script("benchmarks", "thread_probe").main(["--scale", "1e-3", "--repeat", "1"]) == 0
    rows = _json_lines(capsys.readouterr().out)
    assert len(rows) == 4 and all(r["s_1_thread"] > 0 and r["s_2_threads"] > 0 for r in rows)
    assert _script("benchmarks", "thread_probe").main(["--scale", "1e-3", "--repeat", "1", "--kernel", "cache"]) == 0
    (row,) = _json_lines(capsys.readouterr().out)
    assert row["kernel"].startswith("random reads")


def test_convergence_run_of_a_tiny_drum(tmp_path):
    """The row of studies/convergence_study.py and settle_straight_rotate_interleaved.py, simulated,
    then read back from the finished file: the reference regression's drum (200 beads, 0.3 s of
    rotation), with 30 frames for cells of 20 samples."""
    from drumflow.sim import with_overrides

    run_one = _load(REPO / "studies" / "_shared" / "convergence.py").run_one

    cfg = with_overrides(_script("tools", "update_reference").config(domains=1, threads=1), **{"protocol.frames": 30})
    row = run_one(cfg, tmp_path / "run.h5")
    assert row["n_frames"] == 30 and row["dt"] == 0.002 and row["mean_sweeps"] > 0
    assert 0 < row["theta_deg"] < 60 and {"flowing_thickness_d", "max_surface_speed", "mean_T_flowing"} <= set(row)
    assert math.isfinite(row["wall_s_per_simulated_s"]) and row["interleave"] == 4  # the default
    again = run_one(cfg, tmp_path / "run.h5")
    same = [k for k in row if k != "this_call_wall_s" and not (row[k] != row[k] and again[k] != again[k])]  # NaN
    assert {k: again[k] for k in same} == {k: row[k] for k in same}


def test_page_faults(capsys):
    assert _script("benchmarks", "page_faults").main(["--kb", "64", "--calls", "2"]) == 0
    (row,) = _json_lines(capsys.readouterr().out)
    assert row["kb_each"] == 64 and row["us_fresh"] > 0 and row["us_kept"] > 0


def test_interface_claim(state, capsys, numba_threads):
    """The prototype's two sweeps agree bit for bit (it exits otherwise), on one thread too: there the
    second iteration of the parallel loop claims the interface."""
    claim = _script("benchmarks", "interface_claim")
    assert claim.main([state, "--threads", "1", "--sweeps", "3", "--rounds", "1"]) == 0
    (row,) = _json_lines(capsys.readouterr().out)
    assert row["waiting_us_per_sweep"] > 0 and row["claimed_us_per_sweep"] > 0
    assert row["contacts"]["interface"] > 0
