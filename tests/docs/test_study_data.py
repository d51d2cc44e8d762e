"""The committed fields of the friction and bead-size studies (docs/data/friction, docs/data/size)
regenerate their study reports without simulating: the trend and family figures, the points with
their error bars and the laws of summary.json (docs/results.md, "Parameter studies")."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[2] / "docs" / "data"
STUDIES = {
    "friction": ("materials.friction_bead", [0.1, 0.2, 0.4, 0.8]),
    "size": ("beads.d_mean", [3.3, 4.4, 6.6]),
}


@pytest.mark.slow  # 25 s each: a whole study report (make slow); tests/closure/test_trends.py tests the study
@pytest.mark.parametrize("name", sorted(STUDIES))
def test_committed_study_fields_regenerate_the_study_report(name, tmp_path):
    key, xs = STUDIES[name]
    files = sorted((DATA / name).glob("fields_*.nc"))
    assert len(files) == len(xs), files
    out = tmp_path / name
    proc = subprocess.run([sys.executable, "-m", "drumflow.cli", "report", *map(str, files), "--out", str(out),
                           "--formats", "png"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    for fig in ("study_trends", "study_families"):
        assert (out / f"{fig}.png").stat().st_size > 10_000, fig
    study = json.loads((out / "summary.json").read_text())["study"]
    assert study["x_key"] == key
    assert study["x"] == pytest.approx(xs)
    for point in study["points"]:  # one packing per point: the reference spread gives its error bars
        for q in ("K_pile", "K_flowing", "nu_star", "slope_deg", "layer_d"):
            e = point["quantities"][q]
            assert e["source"] == "seed spread" and e["error"] > 0, (point["settings"], q)
    assert set(study["laws"]) >= {"K_pile", "slope_deg", "layer_d", "a_flow", "b_flow", "c_static", "d_static"}
    for law in study["laws"].values():
        assert law["kind"] in ("constant", "linear", "power", "none")
        if law["kind"] in ("linear", "power"):
            for lo, hi in law["intervals"]:
                assert lo <= hi
