"""One function per figure; each takes Fields (+ ClosureResult) and returns a matplotlib Figure.

All quantities in the paper's units (length d, velocity sqrt(g d), temperature g d,
vorticity sqrt(g/d), stream function d sqrt(g d)); colourbars also carry SI.
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from .style import FIT_COLOR, PHASE_COLORS, colorbar, new_figure

PAPER_K = {2.0: 0.4, 4.0: 0.8, 5.0: 1.1, 6.0: 1.1, 10.0: 1.0, 15.0: 0.8}
PAPER_NU_STAR = (0.824, 0.003)


def arr(res, name):
    """res.arrays[name] values as a float array, or None when absent."""
    item = res.arrays.get(name) if res is not None and res.arrays else None
    if item is None:
        return None
    vals = item[1] if isinstance(item, tuple) and len(item) == 2 else item
    return np.asarray(vals, float)


def scalar(res, name, default=np.nan):
    v = res.scalars.get(name, default) if res.scalars else default
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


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


def fig_eos(fields, res):
    """nu against -T/(z cos theta) with the fit nu = nu* + K nu* T/(z cos theta) (paper fig. 8)."""
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    z = np.asarray(fields.z, float)[:, None]
    cos_t = np.cos(np.deg2rad(fields.theta_deg))
    with np.errstate(invalid="ignore", divide="ignore"):
        Xp = np.where(z < 0, -np.asarray(fields.T, float) / (z * cos_t), np.nan)
    nu = np.asarray(fields.nu, float)
    used = arr(res, "eos_used")
    used = (used > 0) if used is not None else np.isfinite(Xp)
    other = ~used & np.isfinite(Xp) & np.isfinite(nu)
    ax.plot(Xp[other], nu[other], ".", color="0.75", ms=2, label="excluded (surface, wall, few samples)")
    ax.plot(Xp[used], nu[used], ".", color="k", ms=2.5, label="cells in the fit")
    xs = np.linspace(0, np.nanmax(Xp[used]) if used.any() else 1.0, 50)
    ax.plot(xs, res.nu_star - res.K * res.nu_star * xs, color=FIT_COLOR,
            label=rf"$\nu_*={res.nu_star:.4f}\pm{res.nu_star_err:.4f}$, $K={res.K:.3f}\pm{res.K_err:.3f}$")
    ax.set_xlabel(r"$-T/(z\cos\theta)$  ($T$ in $gd$, $z$ in $d$)")
    ax.set_ylabel(r"$\nu$")
    if used.any():
        ax.set_xlim(-0.03 * xs[-1], xs[-1] * 1.08)
        lo, hi = _robust(nu[used], 0.5, 100)
        ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.2 * (hi - lo))
    ax.legend(loc="lower left", frameon=False)
    ax.set_title(_title(fields, rf"equation of state, $\theta={fields.theta_deg:.1f}^\circ$"))
    return fig


def _phase_scatter(ax, fields, psi, y):
    ph = np.asarray(fields.phase, float)
    for val, lab in ((0, "static"), (1, "flowing")):
        m = (ph == val) & np.isfinite(y) & (psi > 0)
        ax.plot(psi[m], y[m], ".", ms=2.2, color=PHASE_COLORS[val], alpha=0.6, label=f"cells, {lab}")


def fig_T_vs_psi(fields, res):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    psi = np.asarray(fields.psi, float)
    z = np.asarray(fields.z, float)[:, None]
    T = np.where(z < 0, np.asarray(fields.T, float), np.nan)
    _phase_scatter(ax, fields, psi, T)
    pm = arr(res, "psi_bin_mean")
    pm = res.psi_bin if pm is None else pm
    ok = np.isfinite(res.F)
    std = arr(res, "F_std")
    if std is not None:
        ax.fill_between(pm[ok], (res.F - std)[ok], (res.F + std)[ok], color=FIT_COLOR, alpha=0.15, lw=0)
    ax.plot(pm[ok], res.F[ok], "-", color=FIT_COLOR, label=r"$F(\psi)$ (bin means $\pm$ std)")
    sm = arr(res, "F_smooth")
    if sm is not None:
        ax.plot(res.psi_bin, sm, "--", color="k", lw=0.8, label="smoothing spline (gives $F'$)")
    ax.set_xscale("log")
    ax.set_xlim(res.psi_edges[0], res.psi_edges[-1])
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$T/(gd)$")
    ax.legend(loc="upper left", frameon=False)
    ax.set_title(_title(fields, rf"$T=F(\psi)$, $R^2_F={res.R2_F:.3f}$"))
    return fig


def fig_G_vs_psi(fields, res):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    psi = np.asarray(fields.psi, float)
    Gc = arr(res, "G_cell")
    if Gc is not None:
        _phase_scatter(ax, fields, psi, Gc)
    pm = arr(res, "psi_bin_mean")
    pm = res.psi_bin if pm is None else pm
    ok = np.isfinite(res.G)
    ax.plot(pm[ok], res.G[ok], "-", color=FIT_COLOR, label=r"$G(\psi)$ (bin means)")
    sm = arr(res, "G_smooth")
    if sm is not None:
        ax.plot(res.psi_bin, sm, "--", color="k", lw=0.8, label="smoothing spline (2D solve)")
    ax.set_xscale("log")
    ax.set_xlim(res.psi_edges[0], res.psi_edges[-1])
    vals = np.concatenate([res.G[ok], Gc[np.isfinite(Gc)] if Gc is not None else []])
    lo, hi = _robust(vals, 1, 99)
    ax.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$[q + K F'(\psi)\log T_{\rm ref}]/\sqrt{g/d}$")
    ax.legend(loc="upper left", frameon=False)
    ax.set_title(_title(fields, rf"$G(\psi)$, $R^2_G={res.R2_G:.3f}$"))
    return fig


def _speed_colors(items):
    import matplotlib

    cmap = matplotlib.colormaps["plasma"]
    n = len(items)
    return [cmap(0.1 + 0.75 * i / max(n - 1, 1)) for i in range(n)]


def fig_F_all(items):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    for (f, r), col in zip(items, _speed_colors(items)):
        pm = arr(r, "psi_bin_mean")
        pm = r.psi_bin if pm is None else pm
        ok = np.isfinite(r.F)
        ax.plot(pm[ok], r.F[ok], "o-", ms=2.5, color=col, label=rf"{f.omega_rpm:g} rpm")
    ax.set_xscale("log")
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$F/(gd)$")
    ax.legend(frameon=False, loc="upper left")
    ax.set_title(r"$F(\psi)$ for each rotation speed")
    return fig


def fig_G_all(items):
    fig = new_figure(4.2, 3.2)
    ax = fig.add_subplot()
    allv = []
    for (f, r), col in zip(items, _speed_colors(items)):
        pm = arr(r, "psi_bin_mean")
        pm = r.psi_bin if pm is None else pm
        ok = np.isfinite(r.G)
        ax.plot(pm[ok], r.G[ok], "o-", ms=2.5, color=col, label=rf"{f.omega_rpm:g} rpm")
        allv.append(r.G[ok])
    ax.set_xscale("log")
    v = np.concatenate(allv) if allv else np.array([0.0, 1.0])
    lo, hi = _robust(v, 2, 98)
    ax.set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
    ax.set_xlabel(r"$\psi/(d\sqrt{gd})$")
    ax.set_ylabel(r"$G/\sqrt{g/d}$")
    ax.legend(frameon=False, loc="best")
    ax.set_title(r"$G(\psi)$ for each rotation speed")
    return fig


def fig_psi_compare(fields, res):
    """Measured against predicted psi: 2D maps, difference, and the x = 0 profile with the 1D forms."""
    fig = new_figure(8.2, 5.6)
    axs = fig.subplots(2, 2)
    psi = np.asarray(fields.psi, float)
    pred = arr(res, "psi_pred")
    conv = scalar(res, "newton_converged")
    label_pred = "predicted (2D Newton)"
    if pred is None or not np.isfinite(pred).any():
        last = arr(res, "psi_last_iterate")
        pred = last if last is not None else np.full_like(psi, np.nan)
        label_pred = "last Newton iterate (NOT converged)" if last is not None else "no 2D prediction"
    vmax = np.nanmax(psi) if np.isfinite(psi).any() else 1.0
    _map(fig, axs[0, 0], fields, psi, "psi", cmap="magma", vmin=0, vmax=vmax)
    axs[0, 0].set_title(r"measured $\psi$")
    _map(fig, axs[0, 1], fields, pred, "psi", cmap="magma", vmin=0, vmax=vmax)
    axs[0, 1].set_title(label_pred)
    diff = pred - psi
    dm = np.nanmax(np.abs(diff)) if np.isfinite(diff).any() else 1.0
    _map(fig, axs[1, 0], fields, diff, "psi", cmap="RdBu_r", vmin=-dm, vmax=dm)
    axs[1, 0].set_title(rf"predicted $-$ measured; rel. $L_2$ = {scalar(res, 'psi2d_rel_L2_error'):.3g}")
    ax = axs[1, 1]
    z = np.asarray(fields.z, float)
    meas = arr(res, "psi_x0_measured")
    x0 = scalar(res, "x0_column_x", 0.0)
    j0 = int(np.argmin(np.abs(np.asarray(fields.x, float) - x0)))
    if meas is None:
        meas = psi[:, j0]
    ax.plot(z, meas, "o", color="k", ms=3, label="measured")
    for name, style, lab in (("psi_1d_flow", dict(color=PHASE_COLORS[1], lw=1.6), r"1D flowing, eq. (integrgas) corrected"),
                             ("psi_1d_static_bvp", dict(color=PHASE_COLORS[0], lw=1.6), r"1D static, $\psi=0$ on wall"),
                             ("psi_1d_static", dict(color=PHASE_COLORS[0], ls="--", lw=1.0), r"1D static, from interface"),
                             ("psi_1d_flow_printed", dict(color="0.5", ls=":", lw=1.0), r"eq. (integrgas) as printed")):
        a = arr(res, name)
        if a is not None and np.isfinite(a).any():
            ax.plot(z, a, **style, label=lab)
    ax.plot(z, pred[:, j0], "-", color=FIT_COLOR, lw=0.9, label="2D prediction")
    zi = scalar(res, "z_interface_x0")
    if np.isfinite(zi):
        ax.axvline(zi, color="0.4", lw=0.6, ls="--")
    ok = np.isfinite(meas)
    if ok.any():
        ax.set_xlim(z[ok].min() - 0.5, max(z[ok].max(), 0) + 0.5)
        top = np.nanmax(meas)
        ax.set_ylim(-0.1 * top, 1.25 * top)
    ax.set_xlabel(r"$z/d$ at $x = %.1f\,d$" % x0)
    ax.set_ylabel(r"$\psi/(d\sqrt{gd})$")
    ax.legend(frameon=False, fontsize=6.5, loc="upper left")
    status = "converged" if conv == 1 else ("NOT converged" if conv == 0 else "not solved")
    fig.suptitle(_title(fields, f"consistency check: 2D Newton {status} "
                                f"({scalar(res, 'newton_iterations'):.0f} it.)"))
    for a_ in axs[:, :].ravel()[:3]:
        _interface(a_, fields, color="c", lw=0.7)
    return fig


def fig_K_table(items):
    """K and nu* per speed beside the paper's values (Table 1 and section 4.2 of the paper)."""
    fig = new_figure(8.2, 3.2)
    gs = fig.add_gridspec(1, 3, width_ratios=[1, 1, 1.5])
    ax = fig.add_subplot(gs[0])
    om = np.array([f.omega_rpm for f, _ in items])
    K = np.array([r.K for _, r in items])
    Ke = np.array([r.K_err for _, r in items])
    ax.errorbar(om, K, Ke, fmt="o", color="k", capsize=2, label="this work")
    ax.plot(list(PAPER_K), list(PAPER_K.values()), "s", mfc="none", color=FIT_COLOR, label="paper, Table 1")
    ax.set_xlabel(r"$\Omega$ (rpm)")
    ax.set_ylabel(r"$K$")
    ax.legend(frameon=False)
    ax = fig.add_subplot(gs[1])
    nu = np.array([r.nu_star for _, r in items])
    nue = np.array([r.nu_star_err for _, r in items])
    ax.axhspan(PAPER_NU_STAR[0] - PAPER_NU_STAR[1], PAPER_NU_STAR[0] + PAPER_NU_STAR[1], color=FIT_COLOR,
               alpha=0.2, lw=0, label=r"paper, $0.824\pm0.003$")
    ax.errorbar(om, nu, nue, fmt="o", color="k", capsize=2, label="this work")
    ax.set_xlabel(r"$\Omega$ (rpm)")
    ax.set_ylabel(r"$\nu_*$")
    ax.legend(frameon=False)
    for a_ in fig.axes:
        a_.set_xlim(0, max(16.0, float(np.max(om)) + 1))
    ax = fig.add_subplot(gs[2])
    ax.set_axis_off()
    rows = []
    for f, r in items:
        kp = PAPER_K.get(float(round(f.omega_rpm, 6)))
        rows.append([f"{f.omega_rpm:g}", f"{r.K:.2f} ± {r.K_err:.2f}", "—" if kp is None else f"{kp:.1f}",
                     f"{r.nu_star:.4f} ± {r.nu_star_err:.4f}"])
    tab = ax.table(cellText=rows, colLabels=["Ω (rpm)", "K", "K (paper)", "ν* (paper: 0.824 ± 0.003)"],
                   loc="center", cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    tab.auto_set_column_width(list(range(4)))
    tab.scale(1, 1.3)
    fig.suptitle(r"Equation of state $\nu=\nu_*+K\nu_*T/(z\cos\theta)$ per rotation speed")
    return fig


def fig_collapse(items):
    """R2 of the collapse on F and G (all cells, per phase) against the depth-only null model."""
    fig = new_figure(6.4, 3.0)
    axs = fig.subplots(1, 2)
    om = np.array([f.omega_rpm for f, _ in items])
    for ax, which in zip(axs, ("F", "G")):
        for key, mk, lab in ((f"R2_{which}", "o", "all cells"), (f"R2_{which}_flowing", "^", "flowing"),
                             (f"R2_{which}_static", "v", "static"),
                             (f"R2_{which}_null_depth", "x", "null model: binned on depth z")):
            ax.plot(om, [scalar(r, key) for _, r in items], mk, label=lab)
        ax.set_xlabel(r"$\Omega$ (rpm)")
        ax.set_ylabel(rf"$R^2_{which}$")
        ax.set_title(rf"collapse on ${which}(\psi)$")
    axs[0].legend(frameon=False, fontsize=6.5)
    return fig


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
    ax.legend(frameon=False, fontsize=6.5)
    ax.set_title("scatter about F and G against statistics")
    return fig
