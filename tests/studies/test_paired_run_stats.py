"""studies/paired_run_stats.py: the per-run solver statistics of a paired lanes study."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "paired_run_stats.py"


def _load():
    spec = importlib.util.spec_from_file_location("paired_run_stats", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(lanes, seed, sweeps, theta):
    return {"theta_deg": theta, "flowing_thickness_d": 20.0, "max_surface_speed": 2.7, "mean_T_flowing": 0.05,
            "mean_sweeps": sweeps, "max_overlap_over_d": 0.05, "capped_steps": 0, "wall_s_per_simulated_s": 8.0,
            "interleave": 4, "acceleration": "anderson", "domains": 2, "lanes": lanes, "seed": seed}


def test_pairs_by_seed_and_skips_unpaired_and_other_settings(tmp_path, capsys):
    """lanes 4 = lanes 1 + 1 sweep and + 0.1 deg (+ 0.3 deg on the replication's seeds 2, 3);
    seed 9 has no partner and a straight-sweep row is another setting: neither counts.  Differences
    exact, so a standard error of 0 on the sweeps."""
    one = [_row(1, s, 37.0 + s, 18.0 + s) for s in range(4)] + [{**_row(1, 5, 40.0, 19.0), "interleave": 1}]
    four = [_row(4, s, 38.0 + s, 18.1 + s + (0.2 if s >= 2 else 0.0)) for s in range(4)] + [_row(4, 9, 1.0, 1.0)]
    # lanes 1 rows without the key (files written before it) read lanes 1
    for r in one:
        del r["lanes"]
    (tmp_path / "a.json").write_text(json.dumps({"rows": one}))
    (tmp_path / "b.json").write_text(json.dumps({"rows": four}))
    _load().main([str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--from-seed", "2"])
    out = capsys.readouterr().out
    assert "paired seeds: 4 (0-3)" in out
    assert "mean_sweeps: lanes 1 mean 38.5 max 40; lanes 4 mean 39.5 max 41; paired difference +1 +- 0" in out
    assert "theta_deg, seeds 2- (2): +0.3 +- 0 " in out
    assert "theta_deg, seeds all (4): +0.2 +- 0.058" in out
