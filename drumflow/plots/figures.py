"""One function per figure; each takes Fields (+ ClosureResult) and returns a matplotlib Figure.

All quantities in the paper's units (length d, velocity sqrt(g d), temperature g d,
vorticity sqrt(g/d), stream function d sqrt(g d)); colourbars also carry SI.  The figures read
the typed parts of the ClosureResult (``res.eos``, ``res.fpsi``, ...); a part whose closure step
failed or was skipped is drawn as a panel that says so and why (``res.steps``), never as an
empty panel.

(Over 500 lines: one short function per figure of the paper and of the report, with the panel
helpers they share; the statistics and study figures are in statistics.py and study.py.)
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from drumflow import paper

from .numbers import format_pm
from .style import FIT_COLOR, PHASE_COLORS, REP_STYLES, colorbar, legends_off_data, new_figure

STEP_TITLES = {"eos": "equation of state", "F": "F(psi)", "G": "G(psi)", "collapse": "collapse quality",
               "forms_1d": "1D forms", "consistency_2d": "2D consistency check", "flow": "flow profile"}


def step_note(res, step) -> str:
    """'<step>: <status> -- <reason>' for a step that is not ok (empty when it is)."""
    st = res.status(step)
    if st.ok:
        return ""
    return f"{STEP_TITLES[step]}: {st.status}" + (f" — {st.reason}" if st.reason else "")


_PM = r"\pm"  # the ± of a mathtext label


def estimate(res, errors, name):
    """(value, error, source) of "K_pile", "K_flowing" or "nu_star": from ``errors`` (the item's error
    bars, drumflow.stats.trends.uncertainty: Estimates or their dicts) when given, else the fit's
    standard error (source "fit", which understates the packing spread)."""
    e = (errors or {}).get(name)
    if e is not None:
        get = e.get if isinstance(e, dict) else lambda k: getattr(e, k)
        return float(get("value")), float(get("error") if get("error") is not None else np.nan), get("source")
    eos = res.eos
    if eos is None:
        return np.nan, np.nan, "none"
    if name == "nu_star":
        return float(eos.nu_star), float(eos.nu_star_err), "fit"
    return float(getattr(eos, name)), float(getattr(eos, f"{name}_err")), "fit"


def _sources(res_errors, names=("K_pile", "K_flowing", "nu_star")) -> str:
    """The error sources of a figure's numbers, in words, for its caption."""
    src = sorted({estimate(r, e, n)[2] for r, e in res_errors for n in names} - {"none"})
    return ", ".join(src) if src else "none"


def _legend(ax, **kw):
    """A legend when the panel has labelled artists."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _note(ax, res, step, clear=True):
    """Mark a panel whose data are missing because ``step`` was not done (the reason, wrapped);
    clear: also remove the ticks (the panel has nothing else)."""
    msg = step_note(res, step) or f"{STEP_TITLES[step]}: no result"
    ax.text(0.5, 0.5, textwrap.fill(msg, 48), ha="center", va="center", transform=ax.transAxes,
            fontsize=7, color="#b00000")
    if clear:
        ax.set_xticks([])
        ax.set_yticks([])


def _grid(fields, a):
    """x, z (ascending) and the (nz, nx) array reordered to match."""
    x = np.asarray(fields.x, float)
    z = np.asarray(fields.z, float)
    a = np.asarray(a, float)
    if z[0] > z[-1]:
        z, a = z[::-1], a[::-1]
    if x[0] > x[-1]:
        x, a = x[::-1], a[:, ::-1]
    return x, z, a


def _edges(c):
    h = c[1] - c[0] if c.size > 1 else 1.0
    return np.concatenate([c - h / 2, [c[-1] + h / 2]])


def _map(fig, ax, fields, a, quantity, *, cmap=None, norm=None, vmin=None, vmax=None):
    x, z, a = _grid(fields, a)
    m = ax.pcolormesh(_edges(x), _edges(z), np.ma.masked_invalid(a), cmap=cmap, norm=norm,
                      vmin=None if norm else vmin, vmax=None if norm else vmax, shading="flat", rasterized=True)
    _frame(ax, fields)
    colorbar(fig, m, ax, quantity, fields)
    return m


def _frame(ax, fields):
    R = float(fields.drum_radius_d)
    if np.isfinite(R):
        t = np.linspace(0, 2 * np.pi, 400)
        cx, cz = fields.center_d
        ax.plot(cx + R * np.cos(t), cz + R * np.sin(t), color="0.3", lw=0.6)
    ax.axhline(0.0, color="0.5", lw=0.5, ls=":")
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x/d$")
    ax.set_ylabel(r"$z/d$")
    x = np.asarray(fields.x, float)
    z = np.asarray(fields.z, float)
    ok = np.isfinite(np.asarray(fields.T, float)) | np.isfinite(np.asarray(fields.vx, float))
    if ok.any():
        zz = np.broadcast_to(z[:, None], ok.shape)[ok]
        xx = np.broadcast_to(x[None, :], ok.shape)[ok]
        ax.set_xlim(xx.min() - 1, xx.max() + 1)
        ax.set_ylim(zz.min() - 1, max(zz.max(), 0) + 1)


def _interface(ax, fields, **kw):
    x, z, vx = _grid(fields, fields.vx)
    if np.isfinite(vx).sum() > 4 and np.nanmin(vx) < fields.threshold < np.nanmax(vx):
        ax.contour(x, z, vx, levels=[fields.threshold], colors=kw.get("color", "k"), linewidths=kw.get("lw", 1.0))


def _title(fields, what):
    kind = fields.attrs.get("geometry_kind", "drum")
    if kind != "drum":  # a silo or an incline does not turn
        return f"{what} — {kind}" + (rf", $\theta = {fields.theta_deg:g}^\circ$" if kind == "incline" else "")
    return rf"{what} — $\Omega = {fields.omega_rpm:g}$ rpm"


def _robust(a, lo=1, hi=99):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 0.0, 1.0
    v0, v1 = np.percentile(a, [lo, hi])
    if v1 <= v0:
        v1 = v0 + 1e-12 + abs(v0) * 1e-6
    return float(v0), float(v1)


# ---------------------------------------------------------------------------------------------
def fig_vx_map(fields, res):
    fig = new_figure(5.2, 3.0)
    ax = fig.add_subplot()
    _map(fig, ax, fields, fields.vx, "vx", cmap="viridis")
    _interface(ax, fields)
    ax.set_title(_title(fields, rf"$v_x$, drum frame; line: $v_x = {fields.threshold:g}\sqrt{{gd}}$"))
    return fig


def fig_fields(fields, res):
    """Instantaneous per-bead T, nu, q (left) beside the mean maps (right), paper fig. 7."""
    fig = new_figure(8.0, 7.2)
    axs = fig.subplots(3, 2)
    snap = fields.snapshot
    specs = [("T", "T", "inferno"), ("nu", "nu", "cividis"), ("q", "q", "RdBu_r")]
    for row, (name, quantity, cmap) in enumerate(specs):
        mean = np.asarray(getattr(fields, name), float)
        if name == "q":
            vmax = _robust(np.abs(mean), 1, 98)[1]
            norm = TwoSlopeNorm(0.0, -vmax, vmax)
            lims = dict(norm=norm)
        else:
            v0, v1 = _robust(mean, 1, 99) if name == "nu" else (0.0, _robust(mean, 1, 99)[1])
            lims = dict(vmin=v0, vmax=v1)
        ax = axs[row, 1]
        _map(fig, ax, fields, mean, quantity, cmap=cmap, **lims)
        ax.set_title(f"({'bdf'[row]}) mean {name if name != 'nu' else chr(957)}")
        ax = axs[row, 0]
        if snap is not None and getattr(snap, name, None) is not None and np.size(snap.x):
            vals = np.asarray(getattr(snap, name), float)
            sc = ax.scatter(snap.x, snap.z, c=vals, s=2.5, cmap=cmap, linewidths=0, rasterized=True,
                            **({"norm": TwoSlopeNorm(0.0, -vmax * 3, vmax * 3)} if name == "q" else
                               {"vmin": lims["vmin"], "vmax": lims["vmax"] * (3 if name == "T" else 1)}))
            _frame(ax, fields)
            colorbar(fig, sc, ax, quantity, fields)
            ax.set_title(f"({'ace'[row]}) one snapshot, per bead")
        else:
            ax.text(0.5, 0.5, "no snapshot stored", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
    fig.suptitle(_title(fields, "Granular temperature, volume fraction, vorticity"))
    return fig


def fig_psi_map(fields, res):
    fig = new_figure(5.2, 3.0)
    ax = fig.add_subplot()
    _map(fig, ax, fields, fields.psi, "psi", cmap="magma")
    x, z, p = _grid(fields, fields.psi)
    if np.isfinite(p).sum() > 4 and np.nanmax(p) > 0:
        ax.contour(x, z, p, levels=np.linspace(0, np.nanmax(p), 12)[1:-1], colors="w", linewidths=0.4)
    _interface(ax, fields, color="c")
    ax.set_title(_title(fields, r"stream function $\psi$"))
    return fig


@legends_off_data
def fig_eos(fields, res, errors=None):
    """nu against -T/(z cos theta) with the fit nu = nu* + K nu* T/(z cos theta) (paper fig. 8);
    errors: the item's error bars (drumflow.stats.trends.uncertainty), else the fit's."""
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    z = np.asarray(fields.z, float)[:, None]
    cos_t = np.cos(np.deg2rad(fields.theta_deg))
    with np.errstate(invalid="ignore", divide="ignore"):
        Xp = np.where(z < 0, -np.asarray(fields.T, float) / (z * cos_t), np.nan)
    nu = np.asarray(fields.nu, float)
    eos = res.eos
    used = (np.asarray(eos.used) > 0) if eos is not None and eos.used is not None else np.zeros(nu.shape, bool)
    other = ~used & np.isfinite(Xp) & np.isfinite(nu)
    ax.plot(Xp[other], nu[other], ".", color="0.75", ms=2,
            label="excluded (surface, wall, few samples)" if eos is not None else "cells below the surface")
    if eos is None:
        _note(ax, res, "eos", clear=False)
    else:
        ax.plot(Xp[used], nu[used], ".", color="k", ms=2.5, label="cells in the fit")
        xs = np.linspace(0, np.nanmax(Xp[used]) if used.any() else 1.0, 50)
        nv, ne, nsrc = estimate(res, errors, "nu_star")
        kv, ke, ksrc = estimate(res, errors, f"K_{eos.cells}")
        ax.plot(xs, eos.nu_star - eos.K * eos.nu_star * xs, color=FIT_COLOR,
                label=rf"$\nu_*={format_pm(nv, ne, _PM)}$, $K={format_pm(kv, ke, _PM)}$"
                      + (f" ({ksrc})" if ksrc == nsrc else f" ({nsrc}; {ksrc})"))
        if used.any():
            ax.set_xlim(-0.03 * xs[-1], xs[-1] * 1.08)
            lo, hi = _robust(nu[used], 0.5, 100)
            ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.2 * (hi - lo))
    ax.set_xlabel(r"$-T/(z\cos\theta)$  ($T$ in $gd$, $z$ in $d$)")
    ax.set_ylabel(r"$\nu$")
    _legend(ax, loc="lower left", frameon=False)
    ax.set_title(_title(fields, rf"equation of state, $\theta={fields.theta_deg:.1f}^\circ$"))
    return fig


def _phase_scatter(ax, fields, psi, y):
    ph = np.asarray(fields.phase, float)
    for val, lab in ((0, "static"), (1, "flowing")):
        m = (ph == val) & np.isfinite(y) & (psi > 0)
        ax.plot(psi[m], y[m], ".", ms=2.2, color=PHASE_COLORS[val], alpha=0.6, label=f"cells, {lab}")


def _rep_curves(ax, res, attr, centre):
    """The smooth F (attr "F_curve") or G ("G_curve") of every 2D-check representation."""
    ch = res.check2d
    for sv in (ch.solves if ch is not None else ()):
        y = getattr(sv, attr)
        if y is not None and np.isfinite(y).any():
            ax.plot(centre, y, lw=0.9, **REP_STYLES.get(sv.representation, {}),
                    label=f"{sv.representation} (2D check)")


@legends_off_data
def fig_T_vs_psi(fields, res):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    psi = np.asarray(fields.psi, float)
    z = np.asarray(fields.z, float)[:, None]
    T = np.where(z < 0, np.asarray(fields.T, float), np.nan)
    _phase_scatter(ax, fields, psi, T)
    fp = res.fpsi
    ax.set_xscale("log")
    if fp is None:
        _note(ax, res, "F", clear=False)
        ax.set_title(_title(fields, r"$T$ against $\psi$"))
    else:
        pm = fp.psi_mean if fp.psi_mean is not None else fp.centre
        ok = np.isfinite(fp.mean)
        if fp.std is not None:
            ax.fill_between(pm[ok], (fp.mean - fp.std)[ok], (fp.mean + fp.std)[ok], color=FIT_COLOR, alpha=0.15, lw=0)
        ax.plot(pm[ok], fp.mean[ok], "o", ms=2.5, color=FIT_COLOR, label=r"$F(\psi)$ (bin means $\pm$ std)")
        if fp.smooth is not None:
            ax.plot(fp.centre, fp.smooth, "-", color="k", lw=0.8, label="smoothing spline in $\\psi$ (gives $F'$)")
        _rep_curves(ax, res, "F_curve", fp.centre)
        ax.set_xlim(fp.edges[0], fp.edges[-1])
        ax.set_title(_title(fields, rf"$T=F(\psi)$, $R^2_F={res.R2_F:.3f}$"))
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$T/(gd)$")
    _legend(ax, loc="upper left", frameon=False, fontsize=6.5)
    return fig


@legends_off_data
def fig_G_vs_psi(fields, res):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    gp, fp = res.gpsi, res.fpsi
    ax.set_xscale("log")
    if gp is None or fp is None:
        _note(ax, res, "G" if fp is not None else "F")
        ax.set_title(_title(fields, r"$G(\psi)$"))
    else:
        psi = np.asarray(fields.psi, float)
        Gc = np.asarray(gp.cell, float) if gp.cell is not None else np.full(psi.shape, np.nan)
        _phase_scatter(ax, fields, psi, Gc)
        pm = fp.psi_mean if fp.psi_mean is not None else fp.centre
        ok = np.isfinite(gp.mean)
        ax.plot(pm[ok], gp.mean[ok], "o", ms=2.5, color=FIT_COLOR, label=r"$G(\psi)$ (bin means)")
        if gp.smooth is not None and np.isfinite(gp.smooth).any():
            ax.plot(fp.centre, gp.smooth, "-", color="k", lw=0.8, label="smoothing spline in $\\psi$")
        _rep_curves(ax, res, "G_curve", fp.centre)
        ax.set_xlim(fp.edges[0], fp.edges[-1])
        vals = np.concatenate([gp.mean[ok], Gc[np.isfinite(Gc)]])
        lo, hi = _robust(vals, 1, 99)
        ax.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
        ax.set_title(_title(fields, rf"$G(\psi)$, $R^2_G={res.R2_G:.3f}$"))
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$[q + K F'(\psi)\log T_{\rm ref}]/\sqrt{g/d}$")
    _legend(ax, loc="upper left", frameon=False, fontsize=6.5)
    return fig


def _speed_colors(items):
    import matplotlib

    cmap = matplotlib.colormaps["plasma"]
    n = len(items)
    return [cmap(0.1 + 0.75 * i / max(n - 1, 1)) for i in range(n)]


def _all_speeds(items, which):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    allv, missing = [], []
    for (f, r), col in zip(items, _speed_colors(items)):
        part = r.fpsi if which == "F" else r.gpsi
        if part is None or r.fpsi is None:
            missing.append(f"{f.omega_rpm:g} rpm: " + (step_note(r, "F") or step_note(r, which)))
            continue
        pm = r.fpsi.psi_mean if r.fpsi.psi_mean is not None else r.fpsi.centre
        y = np.asarray(part.mean, float)
        ok = np.isfinite(y)
        ax.plot(pm[ok], y[ok], "o-", ms=2.5, color=col, label=rf"{f.omega_rpm:g} rpm")
        allv.append(y[ok])
    ax.set_xscale("log")
    if not allv:
        ax.text(0.5, 0.5, textwrap.fill("; ".join(missing), 48), ha="center", va="center", transform=ax.transAxes,
                fontsize=7, color="#b00000")
    else:
        if which == "G":
            lo, hi = _robust(np.concatenate(allv), 2, 98)
            ax.set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
        _legend(ax, frameon=False, loc="upper left" if which == "F" else "best")
        if missing:
            ax.text(0.98, 0.02, textwrap.fill("not shown: " + "; ".join(missing), 60), ha="right", va="bottom",
                    transform=ax.transAxes, fontsize=5.5, color="#b00000")
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$F/(gd)$" if which == "F" else r"$G/\sqrt{g/d}$")
    ax.set_title(rf"${which}(\psi)$ for each rotation speed")
    return fig


@legends_off_data
def fig_F_all(items):
    return _all_speeds(items, "F")


@legends_off_data
def fig_G_all(items):
    return _all_speeds(items, "G")


def _fmt_err(v):
    return "—" if not np.isfinite(v) else f"{v:.3g}"


@legends_off_data
def fig_psi_compare(fields, res):
    """Measured against predicted psi: 2D maps, difference, x = 0 profiles of psi (with the 1D
    forms) and of T, and per representation of F and G whether the 2D problem converged and how
    well it predicts psi and T in each phase."""
    fig = new_figure(11.0, 6.0)
    axs = fig.subplots(2, 3)
    psi = np.asarray(fields.psi, float)
    ch = res.check2d
    chosen = ch.solve(ch.chosen) if ch is not None else None
    vmax = np.nanmax(psi) if np.isfinite(psi).any() else 1.0
    _map(fig, axs[0, 0], fields, psi, "psi", cmap="magma", vmin=0, vmax=vmax)
    axs[0, 0].set_title(r"measured $\psi$")
    _interface(axs[0, 0], fields, color="c", lw=0.7)
    if chosen is not None and chosen.psi is not None and np.isfinite(chosen.psi).any():
        pred = np.asarray(chosen.psi, float)
        state = "converged" if chosen.converged == 1 else "last iterate, NOT converged"
        _map(fig, axs[0, 1], fields, pred, "psi", cmap="magma", vmin=0, vmax=vmax)
        axs[0, 1].set_title(f"predicted ({chosen.representation}; {state})")
        diff = pred - psi
        dm = np.nanmax(np.abs(diff)) if np.isfinite(diff).any() else 1.0
        _map(fig, axs[0, 2], fields, diff, "psi", cmap="RdBu_r", vmin=-dm, vmax=dm)
        if chosen.converged == 1:
            axs[0, 2].set_title(rf"pred. $-$ meas.: rel. $L_2$ {chosen.psi_rel_L2:.3g} "
                                rf"(flowing {_fmt_err(chosen.psi_rel_L2_flowing)}, "
                                rf"static {_fmt_err(chosen.psi_rel_L2_static)})",
                                fontsize=7)
        else:
            axs[0, 2].set_title("last iterate $-$ measured (not converged: no error reported)", fontsize=7)
        for a_ in axs[0, 1:]:
            _interface(a_, fields, color="c", lw=0.7)
    else:
        for a_ in axs[0, 1:]:
            _note(a_, res, "consistency_2d")
    # x = 0 profiles
    z = np.asarray(fields.z, float)
    f1 = res.forms1d
    x0 = f1.x0_column_x if f1 is not None else 0.0
    j0 = int(np.argmin(np.abs(np.asarray(fields.x, float) - x0)))
    zc = np.asarray(fields.z, float)
    pile0 = (np.asarray(fields.count)[:, j0] > 0) & (zc < 0)
    ax = axs[1, 0]
    meas = np.where(pile0, psi[:, j0], np.nan)
    ax.plot(z, meas, "o", color="k", ms=3, label="measured")
    if f1 is not None:
        for a, style, lab in ((f1.psi_1d_flow, dict(color=PHASE_COLORS[1], lw=1.6),
                               "1D flowing, eq. (integrgas) corrected"),
                              (f1.psi_1d_static_bvp, dict(color=PHASE_COLORS[0], lw=1.6),
                               r"1D static, $\psi=0$ on wall"),
                              (f1.psi_1d_static, dict(color=PHASE_COLORS[0], ls="--", lw=1.0),
                               "1D static, from interface"),
                              (f1.psi_1d_flow_printed, dict(color="0.5", ls=":", lw=1.0),
                               "eq. (integrgas) as printed")):
            if a is not None and np.isfinite(a).any():
                ax.plot(z, a, **style, label=lab)
        if np.isfinite(f1.z_interface_x0):
            ax.axvline(f1.z_interface_x0, color="0.4", lw=0.6, ls="--")
    else:
        ax.text(0.5, 0.9, textwrap.fill(step_note(res, "forms_1d"), 40), ha="center", va="top",
                transform=ax.transAxes, fontsize=6, color="#b00000")
    axT = axs[1, 1]
    T = np.where(pile0, np.asarray(fields.T, float)[:, j0], np.nan)
    axT.plot(z, T, "o", color="k", ms=3, label="measured $T$")
    for sv in (ch.solves if ch is not None else ()):
        if sv.psi is not None and np.isfinite(sv.psi[:, j0]).any():
            lab = f"2D, {sv.representation}" + ("" if sv.converged == 1 else " (not converged)")
            ax.plot(z, sv.psi[:, j0], lw=0.9, **REP_STYLES.get(sv.representation, {}), label=lab)
            axT.plot(z, sv.T[:, j0], lw=0.9, **REP_STYLES.get(sv.representation, {}),
                     label=rf"$F(\psi_{{pred}})$, {sv.representation}")
    ok = np.isfinite(meas)
    for a_, y in ((ax, meas), (axT, T)):
        if ok.any():
            a_.set_xlim(z[ok].min() - 0.5, max(z[ok].max(), 0) + 0.5)
            top = np.nanmax(y) if np.isfinite(y).any() else 1.0
            a_.set_ylim(-0.1 * top, 1.3 * top)
        a_.set_xlabel(rf"$z/d$ at $x = {x0:.1f}\,d$")
    ax.set_ylabel(r"$\psi/(d\sqrt{gd})$")
    axT.set_ylabel(r"$T/(gd)$")
    # the numbers per representation
    axn = axs[1, 2]
    axn.set_axis_off()
    if ch is None or not ch.solves:
        _note(axn, res, "consistency_2d")
    else:
        rows = []
        for sv in ch.solves:
            rows.append([sv.representation, "yes" if sv.converged == 1 else "NO", f"{sv.iterations:.0f}"] +
                        [_fmt_err(v) if sv.converged == 1 else "—" for v in
                         (sv.psi_rel_L2_flowing, sv.psi_rel_L2_static, sv.T_rel_L2_flowing, sv.T_rel_L2_static)])
        tab = axn.table(cellText=rows, colLabels=["F, G", "conv.", "steps", "ψ flow", "ψ static", "T flow", "T static"],
                        loc="upper center", cellLoc="center")
        tab.auto_set_font_size(False)
        tab.set_fontsize(6.5)
        tab.auto_set_column_width(list(range(7)))
        tab.scale(1, 1.4)
        notes = [f"{sv.representation}: {sv.reason}" for sv in ch.solves if sv.converged != 1]
        ref = [f"{sv.representation} {_fmt_err(sv.T_meas_rel_L2_flowing)} / {_fmt_err(sv.T_meas_rel_L2_static)}"
               for sv in ch.solves]
        axn.text(0.0, 0.6, textwrap.fill("Relative L2 errors of the prediction against the measured fields over the "
                                         "solved cells, per phase. For reference, F(measured ψ) against T "
                                         "(flowing / static): " + "; ".join(ref) + ".", 62)
                 + ("\n" + textwrap.fill("Not converged: " + "; ".join(notes), 62) if notes else ""),
                 transform=axn.transAxes, fontsize=6, va="top")
    if ax.get_legend_handles_labels()[0]:  # the psi profile's legend in the numbers panel's lower part:
        # inside its own panel every place hides some curve (the 1D forms leave it at the top)
        leg = ax.legend(loc="lower left", bbox_to_anchor=(0.0, -0.12), bbox_transform=axn.transAxes, frameon=False,
                        fontsize=6, title=r"$\psi$ at $x = 0$ (left)", title_fontsize=6, alignment="left")
        leg.set_in_layout(False)
    _legend(axT, frameon=False, fontsize=6, loc="upper left")
    status = ("not solved" if ch is None else
              f"{ch.chosen} {'converged' if ch.converged == 1 else 'NOT converged'} ({ch.iterations:.0f} steps)")
    fig.suptitle(_title(fields, f"consistency check, 2D problem: {status}"))
    return fig


@legends_off_data
def fig_flow_vs_speed(items):
    """Free-surface slope, flowing-layer thickness at x = 0 and maximum drum-frame surface speed
    against the rotation speed (the paper quotes the slope at 6 rpm)."""
    fig = new_figure(8.2, 2.8)
    om = np.array([f.omega_rpm for f, _ in items], float)
    flow = [r.flow for _, r in items]
    panels = [
        (r"slope $\theta$ (deg)", [f.theta_deg for f, _ in items]),
        (r"flowing layer at $x=0$ ($d$)", [np.nan if q is None else q.flowing_thickness_d for q in flow]),
        (r"max $v_x$ at the surface ($\sqrt{gd}$)", [np.nan if q is None else q.max_surface_speed for q in flow]),
    ]
    for k, (label, vals) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1)
        vals = np.asarray(vals, float)
        if np.isfinite(vals).any():
            ax.plot(om, vals, "o-", color="k", ms=4, label="this work")
        else:
            _note(ax, items[0][1], "flow")
        if k == 0:
            ax.plot([6.0], [paper.SLOPE_DEG_6RPM], "s", mfc="none", color=FIT_COLOR, label="paper, 6 rpm")
            _legend(ax, frameon=False, fontsize=7)
        ax.set_xlabel(r"$\Omega$ (rpm)")
        ax.set_ylabel(label)
        ax.set_xlim(0, max([16.0] + [float(o) + 1 for o in om]))
    fig.suptitle("Shape of the flow per rotation speed")
    return fig


@legends_off_data
def fig_K_table(items, errors=None):
    """K and nu* per speed beside the paper's values (Table 1 and section 4.2 of the paper).

    errors : optional, per item, its error bars (drumflow.stats.trends.uncertainty; the report's):
        the error bars drawn and tabulated; without them, the fit's standard errors (which
        understate the packing spread), and the figure says so.
    """
    items = list(items)
    errs = list(errors) if errors is not None else [None] * len(items)
    rows_h = 0.2 * (len(items) + 1)  # the table's height (in)
    fig = new_figure(7.6, 3.4 + rows_h)  # the two panels above, the table below them
    gs = fig.add_gridspec(2, 2, height_ratios=[3.0, rows_h])
    ax = fig.add_subplot(gs[0, 0])
    have = [(f, r, e) for (f, r), e in zip(items, errs) if r.eos is not None]
    om = np.array([f.omega_rpm for f, _, _ in have], float)
    sel = have[0][1].eos.cells if have else "pile"
    other = "flowing" if sel == "pile" else "pile"
    mine = np.array([estimate(r, e, f"K_{sel}")[:2] for _, r, e in have], float).reshape(-1, 2)
    ko = np.array([estimate(r, e, f"K_{other}")[:2] for _, r, e in have], float).reshape(-1, 2)
    nu = np.array([estimate(r, e, "nu_star")[:2] for _, r, e in have], float).reshape(-1, 2)
    ax.errorbar(om, mine[:, 0], np.nan_to_num(mine[:, 1]), fmt="o", color="k", capsize=2,
                label=f"this work ({sel} cells)")
    if np.isfinite(ko[:, 0]).any():
        ax.errorbar(om, ko[:, 0], np.nan_to_num(ko[:, 1]), fmt="o", mfc="white", color="0.45", capsize=2,
                    label=f"this work ({other} cells)")
    ax.plot(list(paper.K_TABLE), list(paper.K_TABLE.values()), "s", mfc="none", color=FIT_COLOR,
            label="paper, Table 1")
    ax.set_xlabel(r"$\Omega$ (rpm)")
    ax.set_ylabel(r"$K$")
    ax.set_ylim(0, None)
    _legend(ax, frameon=False, fontsize=6, loc="upper right")
    ax = fig.add_subplot(gs[0, 1])
    ax.axhspan(paper.NU_STAR - paper.NU_STAR_ERR, paper.NU_STAR + paper.NU_STAR_ERR, color=FIT_COLOR,
               alpha=0.2, lw=0, label=rf"paper, ${paper.NU_STAR}\pm{paper.NU_STAR_ERR}$")
    ax.errorbar(om, nu[:, 0], np.nan_to_num(nu[:, 1]), fmt="o", color="k", capsize=2, label="this work")
    ax.set_xlabel(r"$\Omega$ (rpm)")
    ax.set_ylabel(r"$\nu_*$")
    _legend(ax, frameon=False)
    top = max([16.0] + [float(f.omega_rpm) + 1 for f, _ in items])
    for a_ in fig.axes:
        a_.set_xlim(0, top)
    ax = fig.add_subplot(gs[1, :])
    ax.set_axis_off()
    rows = []
    for (f, r), e in zip(items, errs):
        kp = paper.paper_K(f.omega_rpm)
        kp = "—" if kp is None else f"{kp:g}"
        if r.eos is None:
            rows.append([f"{f.omega_rpm:.3g}", r.status("eos").status, "—", kp, "—"])
        else:
            rows.append([f"{f.omega_rpm:.3g}", format_pm(*estimate(r, e, f"K_{sel}")[:2]),
                         format_pm(*estimate(r, e, f"K_{other}")[:2]), kp,
                         format_pm(*estimate(r, e, "nu_star")[:2])])
    tab = ax.table(cellText=rows, colLabels=["Ω (rpm)", f"K ({sel})", f"K ({other})", "K (paper)",
                                             f"ν* (paper: {paper.NU_STAR} ± {paper.NU_STAR_ERR})"],
                   loc="upper center", cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    tab.auto_set_column_width(list(range(5)))
    src = _sources([(r, e) for (_, r), e in zip(items, errs)])
    note = (f"Errors: {src} (docs/method.md, 'Error bars')." if errors is not None else
            "Errors: the fit's standard errors, which understate the packing spread (the report gives "
            "the calibrated ones).")
    fig.supxlabel(note, fontsize=6.5)
    fig.suptitle(r"Equation of state $\nu=\nu_*+K\nu_*T/(z\cos\theta)$ per rotation speed")
    return fig


@legends_off_data
def fig_collapse(items):
    """R2 of the collapse on F and G (all cells, per phase) against the depth-only null model."""
    fig = new_figure(6.4, 3.0)
    axs = fig.subplots(1, 2)
    have = [(f, r) for f, r in items if r.collapse is not None]
    om = np.array([f.omega_rpm for f, _ in have], float)
    for ax, which in zip(axs, ("F", "G")):
        for key, mk, lab in ((f"R2_{which}", "o", "all cells"), (f"R2_{which}_flowing", "^", "flowing"),
                             (f"R2_{which}_static", "v", "static"),
                             (f"R2_{which}_null_depth", "x", "null model: binned on depth z")):
            ax.plot(om, [getattr(r.collapse, key) for _, r in have], mk, label=lab)
        ax.set_xlabel(r"$\Omega$ (rpm)")
        ax.set_ylabel(rf"$R^2_{which}$")
        ax.set_title(rf"collapse on ${which}(\psi)$")
        if not have:
            ax.text(0.5, 0.5, "collapse not computed for any speed", ha="center", va="center",
                    transform=ax.transAxes, fontsize=7, color="#b00000")
    _legend(axs[0], frameon=False, fontsize=6.5)
    return fig


@legends_off_data
def fig_scatter_stats(study):
    """Residual RMS about F and G against the number of samples (frames x runs)."""
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    n = np.asarray(study["n_samples"], float)
    for key, lab in (("rms_F", r"rms$(T-F)$ $(gd)$"), ("rms_G", r"rms$(q+KF'\log T_{\rm ref}-G)$ $(\sqrt{g/d})$")):
        ax.loglog(n, study[key], "o-", label=lab)
    if n.size:
        y0 = np.asarray(study["rms_F"], float)[0]
        ax.loglog(n, y0 * np.sqrt(n[0] / n), "k:", lw=0.8, label=r"$\propto N^{-1/2}$")
    ax.set_xlabel(r"samples $N$ = frames $\times$ runs")
    ax.set_ylabel("residual RMS")
    _legend(ax, frameon=False, fontsize=6.5)
    ax.set_title("scatter about F and G against statistics")
    return fig
