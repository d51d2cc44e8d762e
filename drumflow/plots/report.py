"""draw_report(): the paper's figures, the K table, summary.json and one report.html."""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drumflow import paper
from drumflow._atomic import atomic_output, write_text_atomic
from drumflow.types import STEP_NAMES, STUDY_QUANTITIES, ClosureResult, DrumflowError, Fields, speed_tag

from . import figures as figs, rheology as RH, statistics as ST, study as S
from .numbers import format_pm
from .style import style

__all__ = ["draw_report", "summary_dict"]

_PER_SPEED = [
    ("vx_map", figs.fig_vx_map, "Drum-frame velocity v<sub>x</sub> with the flowing/static interface (paper fig. 1)"),
    ("fields", figs.fig_fields, "Instantaneous (per bead) and mean T, &nu;, q (paper fig. 2)"),
    ("psi_map", figs.fig_psi_map, "Stream function &psi; (paper fig. 3); white: streamlines (iso-&psi;), "
                               "cyan: flowing/static interface"),
    ("eos", figs.fig_eos, "Equation of state: &nu; against &minus;T/(z cos&theta;) with the fit (paper fig. 4)"),
    ("T_vs_psi", figs.fig_T_vs_psi, "T against &psi; coloured by phase, with F(&psi;) (paper fig. 5a)"),
    ("G_vs_psi", figs.fig_G_vs_psi, "q + K F'(&psi;) log T<sub>ref</sub> against &psi;, with G(&psi;) (paper fig. 6a)"),
    ("psi_compare", figs.fig_psi_compare, "Consistency: measured against predicted &psi; (the 2D problem per "
                                       "representation of F and G; x = 0 profiles of &psi; with the 1D forms, "
                                       "and of T)"),
]
_PER_SPEED_STRESS = [
    ("stress_maps", RH.fig_stress_maps, "Pressure, stress ratio &mu; = &tau;/P, shear rate and the residual of the "
                                        "steady momentum balance |r|/(&rho;g), per cell on the analysis axes"),
    ("rheology", RH.fig_rheology, "The rheology on the same cells: &mu;(I) and &nu;(I) with their fits (flowing "
                                  "cells), the creeping cells (&mu; &lt; &mu;<sub>s</sub> and shearing), the "
                                  "fluidity against &nu;, and the three predictions across the layer at x = 0"),
]
_ALL_SPEEDS = [
    ("F_all", figs.fig_F_all, "F(&psi;) for every speed (paper fig. 5b)"),
    ("G_all", figs.fig_G_all, "G(&psi;) for every speed (paper fig. 6b)"),
    ("K_table", figs.fig_K_table, "K and &nu;<sub>*</sub> per speed beside the paper's values (Table 1)"),
    ("flow_vs_speed", figs.fig_flow_vs_speed, "Free-surface slope, flowing-layer thickness at x = 0 and maximum "
                                           "drum-frame surface speed per rotation speed"),
    ("collapse", figs.fig_collapse, "Collapse quality R<sup>2</sup> per speed and phase, against the depth-only "
                                 "null model"),
]

_TAKE_ERRORS = {"eos", "K_table"}  # the figures that print error bars: given the report's (calibrated) ones

_FIELD_SCALARS = ("omega_rpm", "theta_deg", "d_mean_m", "g", "n_frames", "n_runs", "threshold", "drum_radius_d")


def _clean(v):
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def summary_dict(items, uncertainties=None) -> dict:
    """Per speed: every scalar of Fields and ClosureResult (NaN -> null), the closure steps'
    statuses under their file names (step_eos = "ok", step_eos_reason, ...), and with
    ``uncertainties`` (one dict of Estimates per item) each quantity's error bar."""
    speeds = []
    for i, (f, r) in enumerate(items):
        d = {k: _clean(getattr(f, k)) for k in _FIELD_SCALARS}
        d["geometry_kind"] = str(f.attrs.get("geometry_kind", "drum"))
        d.update(K=_clean(r.K), K_err=_clean(r.K_err), nu_star=_clean(r.nu_star), nu_star_err=_clean(r.nu_star_err),
                 R2_F=_clean(r.R2_F), R2_G=_clean(r.R2_G))
        for k, v in r.scalars.items():
            d.setdefault(k, _clean(v))
        d["K_paper"] = paper.paper_K(f.omega_rpm) if d["geometry_kind"] == "drum" else None
        if uncertainties is not None:
            d["uncertainty"] = _uncertainty_dict(uncertainties[i], d["K_paper"])
        speeds.append(d)
    return {
        "speeds": speeds,
        "paper": paper.reference_dict(),
        "units": {"length": "d", "time": "sqrt(d/g)", "velocity": "sqrt(g d)", "temperature": "g d",
                  "vorticity": "sqrt(g/d)", "stream_function": "d sqrt(g d)", "d_mean_m": "m", "g": "m s^-2"},
    }


def _uncertainty_dict(estimates, k_paper) -> dict:
    """Per quantity: value, error, source, packings (from drumflow.stats.trends.uncertainty), and for K
    whether the paper's value lies within 2 errors."""
    out = {n: e.to_dict() for n, e in estimates.items()}
    for name in ("K_pile", "K_flowing"):
        e = estimates.get(name)
        if e is None:
            continue
        inside = (k_paper is not None and math.isfinite(e.value) and math.isfinite(e.error)
                  and abs(e.value - k_paper) <= 2 * e.error)
        out[name]["paper_within_2_errors"] = bool(inside) if k_paper is not None else None
    return out


def _point_label(f: Fields, keys) -> str:
    """The values of a study's keys other than the speed, for one fields file ('' for a speed sweep)."""
    cfg = f.attrs.get("sim_config") or {}
    return ", ".join(f"{k} = {cfg.get(k)!r}" for k in keys if k != "drum.rpm")


MAX_TAG = 60  # characters of a figure's per-point tag


def _tag(f: Fields, used: set, keys=()) -> str:
    kind = f.attrs.get("geometry_kind", "drum")
    t = speed_tag(f.omega_rpm) if kind == "drum" else str(kind)  # a silo or incline does not turn
    cfg = f.attrs.get("sim_config") or {}
    for k in keys:
        if k != "drum.rpm" and k in cfg:
            v = cfg[k]
            t += f"_{k.rsplit('.', 1)[-1]}{v:g}" if isinstance(v, float) else f"_{k.rsplit('.', 1)[-1]}{v}"
    if len(t) > MAX_TAG:  # many keys: a short tag with a digest of the rest (figure file names stay short)
        import hashlib

        t = f"{t[:MAX_TAG - 9]}_{hashlib.sha1(t.encode()).hexdigest()[:8]}"
    base, i = t, 2
    while t in used:
        t = f"{base}_{i}"
        i += 1
    used.add(t)
    return t


def _fmt(v, nd=4):
    if v is None:
        return "—"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        return f"{v:.{nd}g}"
    return html.escape(str(v))


def draw_report(items: Sequence[tuple[Fields, ClosureResult]], out_dir, *, formats=("png", "pdf"), progress=False,
                scatter_study: dict | None = None, study=None, uncertainties=None,
                scatter_floor: dict | None = None) -> dict:
    """Write the report of one or several rotation speeds (or study points) into ``out_dir``.

    items : list of (Fields, ClosureResult), one per rotation speed or study point
    formats : figure formats ("png", "pdf", "svg")
    scatter_study : optional output of drumflow.stats.collapse_scatter, adds its figure
    scatter_floor : optional result of studies/scatter_study.py (its JSON layout): adds the figure of
                    the scatter about F and G against n_eff and the table of the floors
    study : optional drumflow.stats.trends.Study of the items: adds its figures and tables
    uncertainties : optional, per item, drumflow.stats.trends.uncertainty (error bars in the
                    tables and summary.json)
    ``drumflow.report`` (drumflow.pipeline.report) computes the last two and calls this.
    Returns {"figures": {name: {fmt: path}}, "summary": path, "html": path, "files": [paths]}.
    Existing files in out_dir are replaced (the CLI decides about --force).
    """
    items = list(items)
    formats = tuple(formats)
    _check_arguments(items, formats, uncertainties)
    keys = list(study.keys) if study is not None else []
    order = sorted(range(len(items)), key=lambda i: (items[i][0].omega_rpm,
                                                     study.x_of(items[i][0]) if study is not None else 0.0))
    items = [items[i] for i in order]
    if uncertainties is not None:
        uncertainties = [uncertainties[i] for i in order]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    used: set = set()
    tags = [_tag(f, used, keys) for f, _ in items]
    labels = [_point_label(f, keys) for f, _ in items]
    tasks = _figure_tasks(items, tags, scatter_study, scatter_floor, study, uncertainties)
    written, captions = _draw(tasks, out, formats, progress)
    summ = _summary(items, uncertainties, labels, study, scatter_floor, written)
    summary_path = out / "summary.json"
    write_text_atomic(summary_path, json.dumps(summ, indent=2, allow_nan=False))
    html_path = out / "report.html"
    write_text_atomic(html_path, _html(items, tags, summ, written, captions, formats, labels, scatter_floor))
    files = [p for v in written.values() for p in v.values()] + [str(summary_path), str(html_path)]
    return {"figures": written, "summary": str(summary_path), "html": str(html_path), "files": files}


def _check_arguments(items, formats, uncertainties) -> None:
    if not items:
        raise DrumflowError("report: no (Fields, ClosureResult) items given")
    for i, it in enumerate(items):
        if not (isinstance(it, (tuple, list)) and len(it) == 2):
            raise DrumflowError(f"report: item {i} is not a (Fields, ClosureResult) pair")
    bad = [f for f in formats if f not in ("png", "pdf", "svg")]
    if bad or not formats:
        raise DrumflowError(f"report: formats {formats!r}; choose from png, pdf, svg")
    if uncertainties is not None and len(uncertainties) != len(items):
        raise DrumflowError(f"report: {len(uncertainties)} uncertainties for {len(items)} items")


def _figure_tasks(items, tags, scatter_study, scatter_floor, study, uncertainties=None) -> list:
    """(name, make, caption, tag) of every figure of the report, in the page's order; the figures that
    print error bars get the items' ``uncertainties`` (those of the tables), when given."""
    tasks = []
    errs = uncertainties if uncertainties is not None else [None] * len(items)
    for (f, r), e, tag in zip(items, errs, tags):
        for name, fn, cap in _PER_SPEED:
            kw = {"errors": e} if name in _TAKE_ERRORS and e is not None else {}
            tasks.append((f"{name}_{tag}", lambda fn=fn, f=f, r=r, kw=kw: fn(f, r, **kw), cap, tag))
        if f.stress is not None and RH.has_rheology(r):  # runs with stress only (older ones hold none)
            for name, fn, cap in _PER_SPEED_STRESS:
                tasks.append((f"{name}_{tag}", lambda fn=fn, f=f, r=r: fn(f, r), cap, tag))
    for name, fn, cap in _ALL_SPEEDS:
        kw = {"errors": uncertainties} if name in _TAKE_ERRORS and uncertainties is not None else {}
        tasks.append((name, lambda fn=fn, kw=kw: fn(items, **kw), cap, None))
    measured = [(f, r) for f, r in items if f.stress is not None and RH.has_rheology(r)]
    if len(measured) >= 2:
        if study is not None and study.x_key is not None:
            xs, x_label = [study.x_of(f) for f, _ in measured], study.x_key
        else:
            xs, x_label = [f.omega_rpm for f, _ in measured], "drum.rpm"
        tasks.append(("rheology_trends", lambda m=measured, xs=xs, lab=x_label: RH.fig_rheology_trends(m, xs, lab),
                      f"The rheology's fitted numbers against {html.escape(x_label)}: &mu;<sub>s</sub> beside "
                      "tan &theta;, &nu;<sub>max</sub> beside &nu;<sub>*</sub>, the nonlocal amplitude A and the "
                      "creeping share of the static cells, with their jackknife errors", None))
    if scatter_study is not None:
        tasks.append(("scatter_stats", lambda: figs.fig_scatter_stats(scatter_study),
                      "Residual scatter about F and G against the number of samples", None))
    if scatter_floor:
        tasks.append(("scatter_floor", lambda: ST.fig_scatter_floor(scatter_floor),
                      "Does the scatter about F and G vanish with more data? The residual scatter of growing "
                      "subsets against their independent frames, the fit scatter² = noise²/n_eff + floor² (red) "
                      "and the floor with its 95 % interval (band); " + html.escape(str(scatter_floor.get(
                          "source", "studies/scatter_study.py"))), None))
    if study is not None and study.x_key is not None:
        by_x = sorted(items, key=lambda it: study.x_of(it[0]))
        tasks.append(("study_trends", lambda: S.fig_study_trends(study),
                      f"Each quantity against {html.escape(study.x_key)}, with the law chosen by AIC (red) and its "
                      "95 % intervals", None))
        tasks.append(("study_families", lambda: S.fig_study_families(by_x, study),
                      f"F and G coloured by {html.escape(study.x_key)}: raw (left) and rescaled (right), with the "
                      "collapse quality R² about the mean curve", None))
    return tasks


def _draw(tasks, out: Path, formats, progress) -> tuple[dict, dict]:
    """Draw and save every figure (atomically); ({name: {fmt: path}}, {name: (caption, tag)})."""
    it = tasks
    if progress:
        try:
            from tqdm import tqdm

            it = tqdm(tasks, desc="report", unit="fig")
        except ImportError:  # pragma: no cover
            pass
    written: dict[str, dict[str, str]] = {}
    captions = {}
    with style():
        for name, make, cap, tag in it:
            fig = make()
            written[name] = {}
            for fmt in formats:
                p = out / f"{name}.{fmt}"
                with atomic_output(p) as tmp:  # a kill leaves the old figure or the new one, never half
                    fig.savefig(tmp, format=fmt)
                written[name][fmt] = str(p)
            captions[name] = (cap, tag)
            fig.clear()
    return written, captions


def _summary(items, uncertainties, labels, study, scatter_floor, written) -> dict:
    """The content of summary.json (docs/formats.md, section 5)."""
    summ = summary_dict(items, uncertainties)
    for d, label in zip(summ["speeds"], labels):
        if label:
            d["point"] = label  # the study point: its keys other than the speed
    if study is not None:
        summ["study"] = study.to_dict()
    if scatter_floor:
        summ["scatter_floor"] = {k: {"noise": f["noise"], "noise_interval": f["noise_interval"], "floor": f["floor"],
                                     "floor_interval": f["floor_interval"], "units": f.get("units", "")}
                                 for k, f in (scatter_floor.get("fits") or {}).items()}
    summ["figures"] = {k: {fmt: os.path.basename(p) for fmt, p in v.items()} for k, v in written.items()}
    return summ


_CSS = """body{font-family:Georgia,serif;max-width:1100px;margin:2em auto;color:#222;line-height:1.4}
table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}
th{background:#eee}figure{margin:1em 0 2em}figure img{max-width:100%}figcaption{font-size:0.9em;color:#444}
.bad{color:#b00;font-weight:bold}.ok{color:#070}h2{border-bottom:1px solid #ccc}code{font-size:0.9em}"""

# K, nu*, the slope and the paper's K are in the equation-of-state table above it (with their error
# bars): not repeated here; a row whose quantity has an error bar (the study quantities) shows it
_KEY_ROWS = [
    ("omega_rpm", "Ω (rpm)"), ("n_frames", "frames"), ("n_runs", "runs"),
    ("R2_F", "R²_F"), ("R2_F_flowing", "R²_F flowing"), ("R2_F_static", "R²_F static"),
    ("R2_F_null_depth", "R²_F null (depth)"), ("R2_G", "R²_G"), ("R2_G_null_depth", "R²_G null (depth)"),
    ("a_flow", "a (F ≈ a ψ, flowing)"), ("b_flow", "b (G ≈ b, flowing)"), ("c_static", "c (F ≈ c ψ², static)"),
    ("d_static", "d (G ≈ d ψ, static)"), ("psi1d_flow_rms_error", "1D flowing ψ rms error"),
    ("psi1d_static_bvp_rms_error", "1D static ψ rms error"), ("newton_converged", "2D check converged"),
    ("check2d_chosen", "2D check: F, G as"), ("newton_iterations", "2D solver steps"),
    ("newton_residual_rel", "2D relative residual"),
    ("psi2d_rel_L2_error", "2D ψ relative L2 error"), ("vx2d_rel_L2_error", "2D v_x relative L2 error"),
]


def _steps_table(items, sp) -> str:
    """What each closure step did per speed: ok, or partial / failed / skipped and why."""
    rows = ["<h2>Closure steps</h2><table><tr><th>step</th>"
            + "".join(f"<th>{_fmt(d['omega_rpm'])} rpm</th>" for d in sp) + "</tr>"]
    for step in STEP_NAMES:
        cells = []
        for _, r in items:
            st = r.status(step)
            cls = "ok" if st.ok else "bad"
            txt = html.escape(st.status) + (f": {html.escape(st.reason)}" if st.reason else "")
            cells.append(f"<td class='{cls}' style='text-align:left'>{txt}</td>")
        rows.append(f"<tr><th>{html.escape(figs.STEP_TITLES[step])}</th>{''.join(cells)}</tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _check2d_table(items, sp) -> str:
    """Per speed and representation of F and G: converged (why not), steps, psi and T errors per phase."""
    rows = ["<h2>2D consistency check per representation of F and G</h2><p>Laplacian ψ = −K F′(ψ) log T<sub>ref</sub>"
            " + G(ψ) on the pile cells below the free surface; ψ measured on the top cell of each column, ψ = 0 on the "
            "wall; started from the harmonic field of those boundary values; converged when the residual is ≤ tol times"
            " the larger side (RMS). Errors: relative L2 against the measured ψ and T = F(ψ) over the solved cells of "
            "each phase; in brackets, F(measured ψ) against T.</p><table><tr><th>Ω (rpm)</th><th>F, G as</th>"
            "<th>converged</th><th>steps</th><th>relative residual</th><th>ψ flowing</th><th>ψ static</th>"
            "<th>T flowing</th><th>T static</th><th>why it stopped</th></tr>"]
    for (_, r), d in zip(items, sp):
        ch = r.check2d
        if ch is None or not ch.solves:
            rows.append(f"<tr><td>{_fmt(d['omega_rpm'])}</td><td colspan='9' class='bad' style='text-align:left'>"
                        f"{html.escape(figs.step_note(r, 'consistency_2d') or 'not solved')}</td></tr>")
            continue
        for sv in ch.solves:
            conv = sv.converged == 1
            e = [_fmt(float(v), 3) if conv else "—" for v in
                 (sv.psi_rel_L2_flowing, sv.psi_rel_L2_static)]
            t = [(_fmt(float(v), 3) if conv else "—") + f" ({_fmt(float(m), 3)})" for v, m in
                 ((sv.T_rel_L2_flowing, sv.T_meas_rel_L2_flowing), (sv.T_rel_L2_static, sv.T_meas_rel_L2_static))]
            rows.append(f"<tr><td>{_fmt(d['omega_rpm'])}</td><td>{html.escape(sv.representation)}"
                        f"{' (reported)' if sv.representation == ch.chosen else ''}</td>"
                        f"<td class='{'ok' if conv else 'bad'}'>{'yes' if conv else 'NO'}</td>"
                        f"<td>{_fmt(float(sv.iterations))}</td><td>{_fmt(float(sv.residual_rel), 3)}</td>"
                        f"<td>{e[0]}</td><td>{e[1]}</td><td>{t[0]}</td><td>{t[1]}</td>"
                        f"<td style='text-align:left'>{html.escape(sv.reason)}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _img(name, written, formats):
    fmts = written.get(name, {})
    shown = next((f for f in ("png", "svg") if f in fmts), None)
    links = " ".join(f'<a href="{html.escape(os.path.basename(p))}">{f}</a>' for f, p in fmts.items())
    img = f'<img src="{html.escape(os.path.basename(fmts[shown]))}" alt="{name}">' if shown else ""
    return img, links


def _html(items, tags, summ, written, captions, formats, labels, scatter_floor=None) -> str:
    sp = summ["speeds"]
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>drumflow report</title>"
             f"<style>{_CSS}</style></head><body>",
             "<h1>drumflow: Euler-like closure of the rotating-drum flow</h1>",
             "<p>Units: length d (mean bead diameter), velocity √(gd), temperature gd, vorticity √(g/d), "
             "stream function d√(gd). Numbers also in <a href='summary.json'>summary.json</a>.</p>",
             "<h2>Equation of state per speed</h2><p>Errors cover the packing-to-packing spread (docs/method.md, "
             "'Error bars'; the source in brackets: packings, time blocks, seed spread or fit); 'paper inside' "
             "when the paper's K lies within 2 errors.</p><table><tr><th>Ω (rpm)</th><th>K, pile cells (-)</th>"
             "<th>K, flowing cells (-)</th><th>K paper (-)</th><th>paper inside (pile / flowing)</th>"
             "<th>ν* (-)</th><th>ν* paper (-)</th><th>θ (deg)</th></tr>"]
    for d in sp:
        u = _estimates(d)
        inside = " / ".join({True: "yes", False: "no", None: "—"}[u[k].get("paper_within_2_errors")]
                            for k in ("K_pile", "K_flowing"))
        parts.append(f"<tr><td>{_fmt(d['omega_rpm'])}</td>"
                     + "".join(f"<td>{format_pm(u[k]['value'], u[k]['error'])} ({html.escape(u[k]['source'])})</td>"
                               for k in ("K_pile", "K_flowing"))
                     + f"<td>{_fmt(d['K_paper'])}</td><td>{inside}</td>"
                     f"<td>{format_pm(u['nu_star']['value'], u['nu_star']['error'])}</td>"
                     f"<td>{paper.NU_STAR} ± {paper.NU_STAR_ERR}</td>"
                     f"<td>{format_pm(u['slope_deg']['value'], u['slope_deg']['error'])}</td></tr>")
    parts.append("</table>")
    parts.append("<h2>Closure and consistency numbers</h2><table><tr><th></th>"
                 + "".join(f"<th>{_fmt(d['omega_rpm'])} rpm</th>" for d in sp) + "</tr>")
    for key, lab in _KEY_ROWS:
        cells = []
        for d in sp:
            v, u = d.get(key), _estimates(d).get(key)
            if key == "newton_converged":
                cls, txt = ("ok", "yes") if v == 1 else ("bad", "NO") if v == 0 else ("bad", "not solved")
                cells.append(f"<td class='{cls}'>{txt}</td>")
            elif u is not None and u["error"] is not None:
                cells.append(f"<td>{format_pm(u['value'], u['error'])}</td>")
            else:
                cells.append(f"<td>{_fmt(v)}</td>")
        parts.append(f"<tr><th>{html.escape(lab)}</th>{''.join(cells)}</tr>")
    parts.append("</table>")
    if "study" in summ:
        parts.append(_study_html(summ["study"]))
    if scatter_floor:
        parts.append(_floor_html(scatter_floor))
    parts.append(_steps_table(items, sp))
    parts.append(_check2d_table(items, sp))
    for d in sp:
        if d.get("newton_converged") == 0:
            parts.append(f"<p class='bad'>Ω = {_fmt(d['omega_rpm'])} rpm: the 2D problem did NOT converge with "
                         f"{html.escape(str(d.get('check2d_chosen') or 'its F and G'))}; its errors are not "
                         "reported.</p>")
    parts.append("<h2>All speeds</h2>")
    for name, (cap, tag) in captions.items():
        if tag is None:
            img, links = _img(name, written, formats)
            parts.append(f"<figure>{img}<figcaption>{cap} [{links}]</figcaption></figure>")
    for tag, d, label in zip(tags, sp, labels):
        title = f"Ω = {_fmt(d['omega_rpm'])} rpm" + (f", {html.escape(label)}" if label else "")
        u = _estimates(d)
        parts.append(f"<h2>{title}</h2><p>" + ", ".join(
            f"{lab} = {format_pm(u[k]['value'], u[k]['error'])}" for k, lab in _HEADLINE if k in u)
            + f"; {_fmt(d['n_frames'])} frames × {_fmt(d['n_runs'])} runs.</p>")
        for name, (cap, t) in captions.items():
            if t == tag:
                img, links = _img(name, written, formats)
                parts.append(f"<figure>{img}<figcaption>{cap} [{links}]</figcaption></figure>")
        parts.append(_every_scalar(d))
    parts.append("</body></html>")
    return "\n".join(parts)


_HEADLINE = (("K_pile", "K (pile cells)"), ("K_flowing", "K (flowing cells)"), ("nu_star", "ν*"), ("R2_F", "R²_F"),
             ("R2_G", "R²_G"))

# the summary's key of each study quantity (drumflow.types.STUDY_QUANTITIES), where it differs
_SUMMARY_KEY = {"slope_deg": "theta_deg", "layer_d": "flowing_thickness_d", "surface_speed": "max_surface_speed"}
_FIT_ERROR = {"K_pile": "K_pile_err", "K_flowing": "K_flowing_err", "nu_star": "nu_star_err"}


def _estimates(d) -> dict:
    """Per study quantity of one speed's summary: {"value", "error", "source"}, the one error bar the
    report prints for it: the calibrated one (summary's "uncertainty") when the report has them; else
    the fit's standard error for K and nu* (source "fit") and none for the rest."""
    if d.get("uncertainty"):
        return dict(d["uncertainty"])
    out = {}
    for k in STUDY_QUANTITIES:
        err = d.get(_FIT_ERROR[k]) if k in _FIT_ERROR else None
        out[k] = {"value": d.get(_SUMMARY_KEY.get(k, k)), "error": err, "source": "fit" if err is not None else "none"}
    return out


_SHOWN_ELSEWHERE = ("K_err", "nu_star_err", "K_pile_err", "K_flowing_err", "nu_star_pile_err")


def _every_scalar(d) -> str:
    """A speed's scalars of summary.json, each quantity with the report's error bar; the fits' own
    standard errors (which understate the packing spread) are left to summary.json."""
    u = _estimates(d)
    by_key = {_SUMMARY_KEY.get(k, k): e for k, e in u.items() if e.get("error") is not None}
    if f"K_{d.get('eos_cells', 'pile')}" in by_key:  # K is the K of the cells the fit chose
        by_key["K"] = by_key[f"K_{d.get('eos_cells', 'pile')}"]
    rows = []
    for k, v in d.items():
        if isinstance(v, (dict, list)) or k in _SHOWN_ELSEWHERE or k.endswith("_err"):
            continue
        e = by_key.get(k)
        txt = (f"{format_pm(e['value'], e['error'])} ({html.escape(e['source'])})" if e is not None
               else _fmt(v, 6))
        rows.append(f"<tr><th>{html.escape(k)}</th><td>{txt}</td></tr>")
    return ("<details><summary>every scalar (the fits' own standard errors, which understate the packing "
            "spread, are in summary.json)</summary><table><tr><th>scalar</th><th>value</th></tr>"
            + "".join(rows) + "</table></details>")


def _floor_html(result) -> str:
    """The floors of the scatter about F and G per phase, with their intervals, as a table."""
    rows = ["<h2>Statistics: the scatter about F and G</h2><p>A floor compatible with zero says the scatter is "
            "statistical; a floor above zero is a departure from T = F(ψ) and from the G relation that more data "
            "will not remove (docs/results.md, 'Statistics').</p><table><tr><th>quantity, phase</th><th>unit</th>"
            "<th>noise per independent frame (unit)</th><th>floor (unit)</th><th>95 % interval of the floor (unit)</th>"
            "<th>n_eff per frame (-)</th></tr>"]
    for key, fit in (result.get("fits") or {}).items():
        lo, hi = fit["floor_interval"]
        rows.append(f"<tr><td>{html.escape(key.replace('_', ', '))}</td><td>{html.escape(fit.get('units', ''))}</td>"
                    f"<td>{_fmt(fit['noise'])}</td><td>{_fmt(fit['floor'])}</td><td>[{_fmt(lo)}, "
                    f"{_fmt(hi)}]</td><td>{_fmt(fit.get('n_eff_per_frame'))}</td></tr>")
    return "".join(rows) + "</table>"


def _study_html(study) -> str:
    """The study's points (every quantity with its error bar and source) and laws, as tables."""
    keys = study["keys"]
    rows = [f"<h2>Study: {html.escape(', '.join(keys))}</h2>",
            "<p>Error bars: the standard error over a point's packings where it has two or more (of their mean, "
            "or the jackknife of a file that merges them); for one packing, the jackknife over blocks of its "
            "frames, scaled where the paper drum's 6 and 15 rpm packings showed it to understate their spread "
            "(<code>drumflow/data/seed_spread.json</code>); for a file without time blocks, that packing "
            "spread (relative) where known, else the fit's standard error (which understates it). The source "
            "is given per cell.</p>",
            "<table><tr>" + "".join(f"<th>{html.escape(k)}{' (rpm)' if k == 'drum.rpm' else ''}</th>" for k in keys)
            + "".join(f"<th>{html.escape(STUDY_QUANTITIES[n][0])} ({html.escape(STUDY_QUANTITIES[n][1])})</th>"
                      for n in STUDY_QUANTITIES) + "</tr>"]
    for p in study["points"]:
        cells = "".join(f"<td>{_fmt(p['settings'].get(k))}</td>" for k in keys)
        for n in STUDY_QUANTITIES:
            q = p["quantities"][n]
            cells += (f"<td title='{html.escape(q['source'])}, {q['n_packings']} packing(s)'>"
                      f"{format_pm(q['value'], q['error'])}<sub>{html.escape(q['source'][:1])}</sub></td>")
        rows.append(f"<tr>{cells}</tr>")
    rows.append("</table><p>Subscripts: p packings, s seed spread, f fit, n none.</p>")
    if study["laws"]:
        rows.append(f"<h3>Laws in {html.escape(str(study['x_key']))} (AIC among constant, linear, power; 95 % "
                    "intervals)</h3><table><tr><th>quantity</th><th>law</th><th>chi² probability</th>"
                    "<th>AIC constant / linear / power</th></tr>")
        for n, law in study["laws"].items():
            aic = " / ".join(_fmt(law["aic"].get(k), 4) for k in ("constant", "linear", "power"))
            rows.append(f"<tr><th>{html.escape(STUDY_QUANTITIES[n][0])}</th><td style='text-align:left'>"
                        f"{html.escape(law['text'])}</td><td>{_fmt(law['chi2_prob'], 2)}</td><td>{aic}</td></tr>")
        rows.append("</table>")
    else:
        rows.append("<p>Several keys vary independently: laws need one key varied at a time.</p>")
    return "\n".join(rows)
