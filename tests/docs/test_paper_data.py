"""The committed per-speed fields of the paper drum (docs/data/*.nc) regenerate the report of
docs/results.md without simulating: every figure and the per-speed numbers of summary.json."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[2] / "docs" / "data"
SPEEDS = (2, 4, 5, 6, 10, 15)


@pytest.mark.slow  # 40 s: the whole report of six speeds (make slow); the docs gallery draws the same fields by default
def test_committed_fields_regenerate_the_report(tmp_path):
    files = sorted(DATA.glob("fields_rpm*.nc"))
    assert [f.name for f in files] == sorted(f"fields_rpm{s}.nc" for s in SPEEDS)
    out = tmp_path / "report"
    # PNG only: the PDFs are the same figures and double the time of this test
    proc = subprocess.run([sys.executable, "-m", "drumflow.cli", "report", *map(str, files), "--out", str(out),
                           "--formats", "png"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    for name in ("K_table", "F_all", "G_all", "flow_vs_speed", "collapse"):
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    for s in SPEEDS:
        for name in ("eos", "T_vs_psi", "G_vs_psi", "psi_compare", "vx_map"):
            assert (out / f"{name}_rpm{s}.png").is_file(), (name, s)
    summary = json.loads((out / "summary.json").read_text())
    speeds = summary["speeds"]
    assert [round(sp["omega_rpm"], 6) for sp in speeds] == list(map(float, SPEEDS))
    for sp in speeds:
        for key in ("K", "K_err", "nu_star", "nu_star_err", "K_flowing", "theta_deg", "flowing_thickness_d",
                    "max_surface_speed", "R2_F", "R2_G", "n_frames", "n_runs", "K_paper"):
            assert sp.get(key) is not None, (sp["omega_rpm"], key)
        assert sp["n_frames"] == 400
        # the paper's nu* = 0.824 +- 0.003 (section 4.2): within 0.01 at every speed
        assert sp["nu_star"] == pytest.approx(0.824, abs=0.01)
    # the flow thickens and speeds up with the drum speed (the paper's figures 1-2)
    th = [sp["flowing_thickness_d"] for sp in speeds]
    assert th == sorted(th)
