"""The committed ensembles (docs/data/stat2, stat6, stat15: six packings of the paper drum at 2, 6, 15 rpm)
regenerate the reference error data that ships with the package (drumflow/data/seed_spread.json):
the relative spread between packings at 6 rpm and, per quantity, the largest factor by which one
run's time-block jackknife understates it at any of the three speeds (docs/results.md, "Statistics")."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drumflow.io import read_fields

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data"


def _seed_spread(files, out, *extra):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "seed_spread.py"), *map(str, files),
                           "--out", str(out), *map(str, extra)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text())


def test_the_packings_regenerate_the_shipped_seed_spread_and_block_factors(tmp_path):
    ensembles = {rpm: sorted((DATA / f"stat{rpm}").glob(f"fields_rpm{rpm}_run0*.nc")) for rpm in (2, 6, 15)}
    for rpm, files in ensembles.items():
        assert len(files) == 6, rpm
        for p in files:  # one packing each, analysed in 20 time blocks of 20 frames, every run steady
            f, r = read_fields(p)
            assert (r.spread.kind, r.spread.n_subsets, r.spread.frames_per_subset) == ("time blocks", 20.0, 20.0), p
            assert r.steady.unsteady_runs() == [] and f.series["kinetic_energy"].shape == (400,), p
    merged = read_fields(DATA / "stat6" / "fields_rpm6_6packings.nc")[1].spread
    assert (merged.kind, merged.n_subsets) == ("packings", 6.0)
    others = []
    for rpm in (2, 15):
        at = _seed_spread(ensembles[rpm], tmp_path / f"s{rpm}.json")
        committed = DATA / f"stat{rpm}" / f"seed_spread_{rpm}rpm.json"
        assert at["block_factor"] == pytest.approx(json.loads(committed.read_text())["block_factor"], rel=1e-9)
        others.append(committed)
    got = _seed_spread(ensembles[6], tmp_path / "seed_spread.json", "--factors-also", *others)
    shipped = json.loads((ROOT / "drumflow" / "data" / "seed_spread.json").read_text())
    # the same files through the same numpy reductions: equal to rounding (unordered sums, 1e-9)
    for section in ("relative_sd", "block_factor"):
        assert set(got[section]) == set(shipped[section])
        for name, value in shipped[section].items():
            assert got[section][name] == pytest.approx(value, rel=1e-9), (section, name)
    assert all(v >= 1.0 for v in shipped["block_factor"].values())
    assert shipped["time_blocks"]["n_blocks"] == 20
