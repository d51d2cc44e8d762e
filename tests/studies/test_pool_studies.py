"""studies/pool_studies.py: pooling convergence-study rows by setting, and the seed-by-seed comparison."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "pool_studies.py"
KEYS = ("theta_deg", "flowing_thickness_d", "max_surface_speed", "mean_T_flowing")


def _load():
    spec = importlib.util.spec_from_file_location("pool_studies", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _study(path: Path, interleave: int, values: dict[str, np.ndarray], seeds) -> Path:
    rows = [dict({k: float(values[k][a]) for k in KEYS}, dt=0.001, tolerance=0.001, seed=int(s), domains=2,
                 interleave=interleave) for a, s in enumerate(seeds)]
    path.write_text(json.dumps({"preset": "paper", "rpm": 6, "rows": rows}))
    return path


def test_paired_difference_removes_the_packing_noise(tmp_path):
    """B = A + 0.1 + small noise on the same seeds, A spread 10x wider across seeds: the paired
    difference is 0.1 to within its standard error and significant, while Welch's test, blind to
    the pairing, is not."""
    rng = np.random.default_rng(3)
    seeds = range(12)
    a = {k: 19.0 + rng.normal(0.0, 1.0, 12) for k in KEYS}
    b = {k: a[k] + 0.1 + rng.normal(0.0, 0.01, 12) for k in KEYS}
    fa = _study(tmp_path / "a.json", 1, a, seeds)
    fb = _study(tmp_path / "b.json", 4, b, seeds)
    out = tmp_path / "out.json"
    assert _load().main([str(fa), str(fb), "--same", "impulse,0.001,0.001,2,1", "--json", str(out),
                         "--paired", "impulse,0.001,0.001,2,1", "impulse,0.001,0.001,2,4"]) == 0
    res = json.loads(out.read_text())["paired"]
    assert res["seeds"] == list(seeds)
    for k in KEYS:
        r = res["keys"][k]
        want = float(np.mean(b[k] - a[k]))
        assert r["difference"] == pytest.approx(want, rel=1e-12)
        assert abs(r["difference"] - 0.1) < 4 * r["standard_error"]
        assert r["paired_p"] < 1e-6 and r["welch_p"] > 0.05


def test_paired_needs_shared_seeds(tmp_path):
    vals = {k: np.array([19.0, 19.5]) for k in KEYS}
    fa = _study(tmp_path / "a.json", 1, vals, [0, 1])
    fb = _study(tmp_path / "b.json", 4, vals, [2, 3])
    with pytest.raises(SystemExit, match="share 0 seed"):
        _load().main([str(fa), str(fb), "--paired", "impulse,0.001,0.001,2,1", "impulse,0.001,0.001,2,4"])
    with pytest.raises(SystemExit, match="no group 'impulse,0.001,0.001,2,8'"):
        _load().main([str(fa), str(fb), "--paired", "impulse,0.001,0.001,2,1", "impulse,0.001,0.001,2,8"])


def test_paired_compares_the_solver_figures_where_both_groups_hold_them(tmp_path, capsys):
    """Group B runs one sweep per step more than A on every seed, and a seed only B ran does not
    count: the difference is exactly 1 (standard error 0); rows without the figures print none."""
    vals = {k: np.array([19.0, 19.5, 20.0]) for k in KEYS}
    fa = _study(tmp_path / "a.json", 1, vals, [0, 1, 2])
    fb = _study(tmp_path / "b.json", 4, vals, [0, 1, 2])
    _load().main([str(fa), str(fb), "--paired", "impulse,0.001,0.001,2,1", "impulse,0.001,0.001,2,4"])
    assert "the solver, seed by seed" not in capsys.readouterr().out
    for path, sweeps in ((fa, [37.0, 38.0, 39.0]), (fb, [38.0, 39.0, 40.0, 1.0])):
        rows = json.loads(path.read_text())["rows"]
        if len(sweeps) > len(rows):  # a seed that only B ran
            rows.append(dict(rows[0], seed=9))
        for r, n in zip(rows, sweeps):
            r.update(mean_sweeps=n, max_overlap_over_d=0.05, capped_steps=0, wall_s_per_simulated_s=8.0)
        path.write_text(json.dumps({"rows": rows}))
    out = tmp_path / "out.json"
    _load().main([str(fa), str(fb), "--json", str(out), "--paired", "impulse,0.001,0.001,2,1",
                  "impulse,0.001,0.001,2,4"])
    printed = capsys.readouterr().out
    assert ("mean_sweeps: impulse,0.001,0.001,2,1 mean 38 max 39; impulse,0.001,0.001,2,4 mean 39 max 40; "
            "difference +1 +- 0") in printed
    res = json.loads(out.read_text())["paired"]
    assert res["seeds"] == [0, 1, 2]
    assert res["run_stats"]["mean_sweeps"]["difference"] == 1.0
    assert res["run_stats"]["mean_sweeps"]["standard_error"] == 0.0
