"""The committed 6 rpm ensemble (docs/data/stat6: six packings of the paper drum) regenerates the
reference error data that ships with the package (drumflow/data/seed_spread.json): the relative
spread between packings and the factor by which one run's time-block jackknife understates it
(docs/results.md, "Statistics")."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drumflow.io import read_fields

ROOT = Path(__file__).resolve().parents[2]
STAT6 = ROOT / "docs" / "data" / "stat6"


def test_the_packings_regenerate_the_shipped_seed_spread_and_block_factors(tmp_path):
    files = sorted(STAT6.glob("fields_rpm6_run0*.nc"))
    assert len(files) == 6
    for p in files:  # one packing each, analysed in 20 time blocks of 20 frames
        spread = read_fields(p)[1].spread
        assert (spread.kind, spread.n_subsets, spread.frames_per_subset) == ("time blocks", 20.0, 20.0), p
    out = tmp_path / "seed_spread.json"
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "seed_spread.py"), *map(str, files),
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(out.read_text())
    shipped = json.loads((ROOT / "drumflow" / "data" / "seed_spread.json").read_text())
    # the same files through the same numpy reductions: equal to rounding (unordered sums, 1e-9)
    for section in ("relative_sd", "block_factor"):
        assert set(got[section]) == set(shipped[section])
        for name, value in shipped[section].items():
            assert got[section][name] == pytest.approx(value, rel=1e-9), (section, name)
    assert all(v >= 1.0 for v in shipped["block_factor"].values())
    assert shipped["time_blocks"]["n_blocks"] == 20
