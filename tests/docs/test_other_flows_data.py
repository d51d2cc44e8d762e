"""The committed results of the other flows (docs/data/silo, docs/data/incline; docs/results.md,
"Other flows") regenerate from their own data: the closure of each fields file (a run of the
``silo`` and ``incline`` presets, made by ``drumflow reproduce --preset silo|incline``) from its
fields, the Beverloo fit from the discharges of studies/silo_beverloo.py, the Bagnold fits from the
profiles of studies/incline_study.py."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from drumflow.closure import ClosureWarning, fit_closure
from drumflow.io import read_fields
from drumflow.stats.flow_laws import fit_bagnold, fit_beverloo

DATA = Path(__file__).resolve().parents[2] / "docs" / "data"
# least squares and sparse solves (BLAS, CPU-specific kernels): equal to this relative tolerance on
# any x86-64 CPU, not bit for bit
RTOL = 1e-6


@pytest.mark.parametrize("path", [DATA / "silo" / "fields_silo.nc", DATA / "incline" / "fields_incline.nc"],
                         ids=["silo", "incline"])
def test_each_flow_regenerates_its_closure_from_its_fields(path):
    fields, stored = read_fields(path)
    kind = path.parent.name
    assert fields.attrs["geometry_kind"] == kind and "surface_shift_d" in fields.attrs
    with warnings.catch_warnings():  # a step the stored result also reports partial (no static phase)
        warnings.simplefilter("ignore", ClosureWarning)
        again = fit_closure(fields, stored.options)
    assert again.failed_steps == stored.failed_steps
    for name in ("K", "nu_star", "R2_F", "R2_G"):
        assert getattr(again, name) == pytest.approx(getattr(stored, name), rel=RTOL), name
    assert again.check2d.psi_rel_L2 == pytest.approx(stored.check2d.psi_rel_L2, rel=RTOL)


def test_the_beverloo_fit_is_the_one_of_the_stored_discharges():
    data = json.loads((DATA / "silo" / "beverloo.json").read_text())
    fit = data["fit"]
    again = fit_beverloo(fit["outlets_d"], fit["q"], fit["q_error"])
    assert again.C == pytest.approx(fit["C"], rel=RTOL) and again.k == pytest.approx(fit["k"], rel=RTOL)
    # the outlets left out are the unsteady ones, by the stated rule
    left_out = [r["outlet_d"] for r in data["runs"] if r["outlet_d"] not in fit["outlets_d"]]
    assert all(abs(r["half_difference"]) > 0.2 for r in data["runs"] if r["outlet_d"] in left_out)


def test_the_bagnold_fits_are_the_ones_of_the_stored_profiles():
    path = DATA / "incline" / "incline.json"
    if not path.exists():
        pytest.skip("docs/data/incline/incline.json: studies/incline_study.py not committed yet")
    for run in json.loads(path.read_text())["runs"]:
        if "bagnold" not in run or "error" in run["bagnold"]:
            continue
        p = run["profile"]
        fit = fit_bagnold(np.asarray(p["z_d"]), np.asarray(p["vx"]), run["surface_d"], z_min=2.0)
        assert fit.exponent == pytest.approx(run["bagnold"]["exponent"], rel=RTOL)


def test_the_incline_carries_tan_theta_in_its_measured_stress():
    # steady uniform flow down a slope: the momentum balance makes sigma_xz / sigma_zz = tan(theta)
    # at every depth (GDR MiDi 2004), kinetic and contact stress together. Over the layer's interior
    # (3 d from the base and from the surface) the rows of the measured fields scatter by 1 % about it
    # (100 frames; rows 1 d apart share beads' contacts, so they are not independent): 1.5 % row by
    # row, and 1 % for the interior taken together (0.443 against tan 24 deg = 0.445 here)
    fields, _ = read_fields(DATA / "incline" / "fields_incline.nc")
    s = fields.stress
    z = np.asarray(fields.z)
    base = z[np.isfinite(np.nanmean(np.asarray(s["sigma_zz"]), axis=1))].min()
    rows = (z > base + 3.0) & (z < -3.0)
    sxz = np.nanmean(np.asarray(s["sigma_xz"])[rows], axis=1)
    szz = np.nanmean(np.asarray(s["sigma_zz"])[rows], axis=1)
    assert rows.sum() >= 8
    tan = np.tan(np.radians(fields.theta_deg))
    assert -sxz.sum() / szz.sum() == pytest.approx(tan, rel=0.01)
    np.testing.assert_allclose(-sxz / szz, tan, rtol=0.015)


def test_the_flow_laws_hold_with_their_stated_tolerances():
    # Beverloo (2D): over the steady outlets the law fits the discharge to an RMS 3 % (measured 1.2 %),
    # with k in the range of the fits to disks and spheres (0 < k < 3)
    fit = json.loads((DATA / "silo" / "beverloo.json").read_text())["fit"]
    assert fit["residual"] < 0.03 and 0.0 < fit["k"] < 3.0 and len(fit["outlets_d"]) >= 4
    # Bagnold: the free exponent of every steady layer of 10 d or more lies within 1.5 +- 0.35, their
    # median within 1.5 +- 0.1 (measured 1.41-1.81, median 1.50)
    runs = json.loads((DATA / "incline" / "incline.json").read_text())["runs"]
    n = [r["bagnold"]["exponent"] for r in runs if r["state"] == "steady" and r["thickness_d"] >= 10]
    assert len(n) >= 6
    assert all(abs(v - 1.5) < 0.35 for v in n) and abs(float(np.median(n)) - 1.5) < 0.1


def test_h_stop_brackets_are_consistent_and_fall_with_the_thickness():
    # a flowing layer slowed to theta stops below h_stop(theta) (Pouliquen 1999): at each thickness
    # every angle where it stopped lies below every angle where it flowed on, and thicker layers
    # stop only at gentler slopes
    data = json.loads((DATA / "incline" / "hstop.json").read_text())
    brackets = sorted(data["h_stop"], key=lambda b: b["thickness_d"])
    assert len(brackets) >= 3
    for b in brackets:
        runs = [r for r in data["runs"] if r["count"] == b["count"]]
        stop = [r["angle_deg"] for r in runs if r["stopped"]]
        flow = [r["angle_deg"] for r in runs if not r["stopped"]]
        assert stop and flow and max(stop) < min(flow), b
        assert (b["stops_at_deg"], b["flows_at_deg"]) == (max(stop), min(flow))
    lows = [b["stops_at_deg"] for b in brackets]
    assert lows == sorted(lows, reverse=True) and lows[0] > lows[-1]
