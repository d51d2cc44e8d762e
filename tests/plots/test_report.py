"""report(): every figure written and non-empty, summary.json complete, report.html links only existing files."""

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from drumflow import report  # the public entry point: the study and error bars included
from drumflow.closure import ClosureWarning, fit_closure
from drumflow.types import DrumflowError
from tests.closure.manufactured import exp_layer_fields

PER_SPEED = ["vx_map", "fields", "psi_map", "eos", "T_vs_psi", "G_vs_psi", "psi_compare"]
ALL_SPEEDS = ["F_all", "G_all", "K_table", "flow_vs_speed", "collapse",
              "scatter_floor"]  # the shipped 6 rpm scatter study (drumflow/data/scatter_floor.json)
STUDY = ["study_trends", "study_families"]  # two speeds or more are a study of the speed


def _tables(page: str) -> list[list[list[str]]]:
    """Every <table> of an HTML page as rows of cell texts (the standard library's parser: the page must
    parse, every table closed)."""
    from html.parser import HTMLParser

    class Tables(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tables, self.open_tables = [], 0
            self.row = self.cell = None

        def handle_starttag(self, tag, attrs):
            if tag == "table":
                self.tables.append([])
                self.open_tables += 1
            elif tag == "tr":
                self.row = []
            elif tag in ("td", "th"):
                self.cell = []

        def handle_endtag(self, tag):
            if tag in ("td", "th") and self.cell is not None:
                self.row.append("".join(self.cell).strip())
                self.cell = None
            elif tag == "tr" and self.row is not None:
                self.tables[-1].append(self.row)
                self.row = None
            elif tag == "table":
                self.open_tables -= 1

        def handle_data(self, data):
            if self.cell is not None:
                self.cell.append(data)

    parser = Tables()
    parser.feed(page)
    parser.close()
    assert parser.open_tables == 0, "a <table> is not closed"
    return parser.tables


def _check_outputs(out_dir: Path, result, expected_names, formats):
    assert set(result["figures"]) == set(expected_names)
    for name in expected_names:
        assert set(result["figures"][name]) == set(formats)
        for fmt, p in result["figures"][name].items():
            p = Path(p)
            assert p.parent == out_dir and p.suffix == "." + fmt
            assert p.is_file() and p.stat().st_size > 1000
    for p in result["files"]:
        assert Path(p).is_file() and Path(p).stat().st_size > 0
    page = Path(result["html"]).read_text()
    refs = re.findall(r'(?:src|href)="([^"#]+)"', page) + re.findall(r"(?:src|href)='([^'#]+)'", page)
    assert refs
    for ref in refs:
        assert "/" not in ref and not ref.startswith("http"), ref  # relative, inside out_dir
        assert (out_dir / ref).is_file(), ref
    shown = set(re.findall(r'<img src="([^"]+)"', page))
    for name in expected_names:  # every figure appears on the page
        assert f"{name}.png" in shown
    assert "<script" not in page and "@import" not in page  # offline: nothing to fetch, no script to run
    tables = _tables(page)
    assert tables
    for rows in tables:  # every table parses: a header row, then rows of as many cells, none empty
        assert len(rows) >= 2 and rows[0], rows[:1]
        for row in rows[1:]:
            assert len(row) == len(rows[0]), (rows[0], row)
            assert all(cell for cell in row), row
    return page


def test_report_one_speed(tmp_path):
    f = exp_layer_fields(sigma_T=0.001, sigma_nu=0.002, seed=1)
    r = fit_closure(f)
    out = tmp_path / "rep"
    res = report([(f, r)], out, formats=("png",))  # the other formats: test_every_format_is_written_atomically
    names = [f"{n}_rpm6" for n in PER_SPEED] + ALL_SPEEDS
    page = _check_outputs(out, res, names, ("png",))
    assert Path(res["figures"]["eos_rpm6"]["png"]).read_bytes().startswith(b"\x89PNG")
    summ = json.loads(Path(res["summary"]).read_text())
    (s,) = summ["speeds"]
    for key in ("K", "K_err", "nu_star", "nu_star_err", "theta_deg", "omega_rpm", "d_mean_m", "g", "n_frames",
                "n_runs", "R2_F", "R2_G"):
        assert key in s
    assert s["K"] == pytest.approx(r.K) and s["nu_star"] == pytest.approx(r.nu_star)
    assert s["omega_rpm"] == 6.0 and s["K_paper"] == 1.1
    for k, v in r.scalars.items():  # every scalar of the closure is in the summary
        assert k in s
        if isinstance(v, str):
            assert s[k] == v
        else:
            assert (s[k] is None) == (not np.isfinite(v))
    assert s["step_eos"] == "ok" and s["check2d_chosen"] == "spline"
    assert summ["paper"]["nu_star"] == 0.824
    assert f"{r.K:.3g}" in page and "1.1" in page
    from drumflow.io.reference import read_scatter_floor

    shipped = read_scatter_floor()["fits"]
    assert set(summ["scatter_floor"]) == {"F_flowing", "F_static", "G_flowing", "G_static"}
    for key, fit in summ["scatter_floor"].items():  # the floors with their intervals, as measured
        assert fit["floor"] == shipped[key]["floor"] and fit["floor_interval"] == shipped[key]["floor_interval"]
        assert fit["floor_interval"][0] <= fit["floor"] <= fit["floor_interval"][1]
    assert "Statistics: the scatter about F and G" in page


def test_report_several_speeds_with_failed_newton_and_no_snapshot(tmp_path):
    f2 = exp_layer_fields(V=1.2, lam=1.5, omega_rpm=2, sigma_T=0.001, seed=2, with_snapshot=False)
    f15 = exp_layer_fields(V=3.5, lam=3.5, omega_rpm=15, sigma_T=0.001, seed=15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ClosureWarning)
        items = [(f15, fit_closure(f15)), (f2, fit_closure(f2, max_iter=1))]
    out = tmp_path / "multi"
    res = report(items, out, formats=("png",), scatter_study={"n_samples": [100, 400], "rms_F": [0.02, 0.01],
                                                              "rms_G": [0.2, 0.1]})
    names = [f"{n}_rpm{rpm}" for rpm in (2, 15) for n in PER_SPEED] + ALL_SPEEDS + STUDY + ["scatter_stats"]
    page = _check_outputs(out, res, names, ("png",))
    summ = json.loads(Path(res["summary"]).read_text())
    assert summ["study"]["keys"] == ["drum.rpm"] and summ["study"]["x"] == [2.0, 15.0]
    assert summ["study"]["laws"]["K_pile"]["kind"] == "too few points"  # two speeds: no law
    for s in summ["speeds"]:
        u = s["uncertainty"]["K_pile"]
        assert u["value"] == pytest.approx(s["K_pile"]) and u["source"] in ("seed spread", "fit")
        assert u["paper_within_2_errors"] == (abs(u["value"] - s["K_paper"]) <= 2 * u["error"])
    assert [s["omega_rpm"] for s in summ["speeds"]] == [2.0, 15.0]  # sorted by speed
    assert [s["K_paper"] for s in summ["speeds"]] == [0.4, 0.8]
    assert summ["speeds"][0]["newton_converged"] == 0 and summ["speeds"][0]["psi2d_L2_error"] is None
    assert summ["speeds"][1]["newton_converged"] == 1
    assert Path(res["figures"]["fields_rpm2"]["png"]).stat().st_size > 1000
    assert "did NOT converge" in page


def test_report_refuses_empty_input(tmp_path):
    with pytest.raises(DrumflowError, match="no \\(Fields, ClosureResult\\) items"):
        report([], tmp_path)
    with pytest.raises(DrumflowError, match="formats"):
        report([(None, None)], tmp_path, formats=("gif",))


def test_figures_survive_a_result_read_from_a_bare_file():
    """A ClosureResult with only the core numbers (as a foreign file gives) still plots, and the
    panels without data say why."""
    from drumflow.closure_results import closure_from_flat
    from drumflow.plots import figures as F
    from drumflow.plots.style import style

    f = exp_layer_fields(with_snapshot=False)
    full = fit_closure(f, solve_2d=False)
    r = closure_from_flat(K=full.K, K_err=full.K_err, nu_star=full.nu_star, nu_star_err=full.nu_star_err,
                          psi_bin=full.psi_bin, psi_edges=full.psi_edges, F=full.F, G=full.G,
                          F_count=full.F_count, R2_F=full.R2_F, R2_G=full.R2_G)
    with style():
        for fn in (F.fig_vx_map, F.fig_fields, F.fig_psi_map, F.fig_eos, F.fig_T_vs_psi, F.fig_G_vs_psi,
                   F.fig_psi_compare):
            fig = fn(f, r)
            assert fig.axes
        for fn in (F.fig_F_all, F.fig_G_all, F.fig_K_table, F.fig_collapse):
            assert fn([(f, r)]).axes


def test_every_format_is_written_atomically(tmp_path):
    """Each figure is saved once per format asked, with that format's own bytes, and nothing else is left
    in the folder (no temporary file of the atomic write). One small figure: the whole reports above
    draw in png only, which is what most of their time goes to."""
    import matplotlib.figure

    R = __import__("importlib").import_module("drumflow.plots.report")

    def make():
        fig = matplotlib.figure.Figure(figsize=(2, 2))
        fig.add_subplot().plot([0, 1], [1, 0])
        return fig

    written, captions = R._draw([("line", make, "a line", None)], tmp_path, ("png", "pdf", "svg"), False)
    assert set(written["line"]) == {"png", "pdf", "svg"} and captions["line"] == ("a line", None)
    magic = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}
    for fmt, path in written["line"].items():
        assert Path(path) == tmp_path / f"line.{fmt}"
        assert Path(path).read_bytes().startswith(magic[fmt]), fmt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line.pdf", "line.png", "line.svg"]
