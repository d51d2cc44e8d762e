"""The figures of the other flows' own checks (docs/method.md, "Geometries"; docs/results.md,
"Other flows"): the silo's discharge against the 2D Beverloo law, the incline's Bagnold profiles,
and mu(I) from the incline's slopes beside the drum's law.  Drawn from plain arrays and the fits
of drumflow.stats.flow_laws, computing nothing of their own beyond the laws' curves."""

from __future__ import annotations

import numpy as np

from .style import FIT_COLOR, legends_off_data, new_figure

__all__ = ["fig_beverloo", "fig_bagnold_profiles", "fig_mu_of_I", "fig_stop_start"]


@legends_off_data
def fig_beverloo(outlet_d, q, q_error, fit, unsteady_d=(), unsteady_q=()):
    """q = Q/(rho_2D sqrt(g) d^1.5) against D/d with the fitted C (D/d - k)^(3/2); left panel as
    q^(2/3), where the law is a straight line crossing zero at D = k d."""
    fig = new_figure(8.0, 3.4)
    ax1, ax2 = fig.subplots(1, 2)
    D = np.asarray(outlet_d, float)
    q = np.asarray(q, float)
    qe = np.asarray(q_error, float)
    grid = np.linspace(min(fit.k, D.min()) * 0.98, D.max() * 1.05, 200)
    law = fit.C * np.clip(grid - fit.k, 0, None) ** 1.5
    label = rf"$C = {fit.C:.2f}$, $k = {fit.k:.2f}$"
    ax1.errorbar(D, q ** (2 / 3), yerr=(2 / 3) * q ** (-1 / 3) * qe, fmt="o", color="k", label="steady discharge")
    ax1.plot(grid, law ** (2 / 3), color=FIT_COLOR, label=label)
    ax2.errorbar(D, q, yerr=qe, fmt="o", color="k", label="steady discharge")
    ax2.plot(grid, law, color=FIT_COLOR, label=label)
    if len(unsteady_d):
        ax1.plot(unsteady_d, np.asarray(unsteady_q, float) ** (2 / 3), "x", color="grey", label="intermittent")
        ax2.plot(unsteady_d, unsteady_q, "x", color="grey", label="intermittent")
    ax1.set(xlabel="$D/d$", ylabel=r"$q^{2/3}$", title="2D Beverloo: a straight line")
    ax2.set(xlabel="$D/d$", ylabel=r"$q = Q/(\rho_{2D}\sqrt{g}\,d^{3/2})$", title="silo discharge")
    for ax in (ax1, ax2):
        ax.legend()
    return fig


@legends_off_data
def fig_bagnold_profiles(profiles):
    """v_x against depth below the surface for each steady layer, with its Bagnold fit.

    profiles: sequence of (label, z (d), v_x (sqrt(g d)), surface h (d), BagnoldFit or None)."""
    fig = new_figure(5.2, 4.0)
    ax = fig.subplots()
    for k, (label, z, vx, h, fit) in enumerate(profiles):
        color = f"C{k}"
        z = np.asarray(z, float)
        ax.plot(vx, z, "o", ms=3, color=color, label=label)
        if fit is not None:
            zz = np.linspace(2.0, h, 100)
            ax.plot(fit.surface_speed - fit.amplitude * (h - zz) ** 1.5, zz, "-", color=color, lw=1)
    ax.set(xlabel=r"$v_x/\sqrt{gd}$", ylabel="$z/d$ above the base", title="Bagnold profiles (lines: 3/2 law)")
    ax.legend()
    return fig


@legends_off_data
def fig_mu_of_I(inertial, mu, law, others=()):
    """mu = tan(theta) against the layer's inertial number I (the incline's steady runs), with the fitted linear law
    (mu_1, b) and other laws to compare: others = (label, mu_1, b, I range)."""
    fig = new_figure(5.2, 4.0)
    ax = fig.subplots()
    inertial = np.asarray(inertial, float)
    ax.plot(inertial, mu, "o", color="k", label=r"incline: $\tan\theta$, median $I$ of the layer")
    grid = np.linspace(0.0, inertial.max() * 1.15, 100)
    ax.plot(grid, law[0] + law[1] * grid, color=FIT_COLOR, label=rf"fit: ${law[0]:.2f} + {law[1]:.2f}\,I$")
    for k, (label, m1, b, (lo, hi)) in enumerate(others):
        g = np.linspace(lo, hi, 50)
        ax.plot(g, m1 + b * g, ls="--", color=f"C{k + 1}", label=label)
    ax.set(xlabel="$I$", ylabel=r"$\mu$", title=r"$\mu(I)$ from the inclined plane")
    ax.legend()
    return fig


@legends_off_data
def fig_stop_start(stop, start=()):
    """The angles that bracket h_stop (a flowing layer slowed down: it stops at the lower angle and
    flows on at the upper) and h_start (a layer at rest: it stays at the lower, starts at the upper),
    against the layer's thickness.  stop, start: sequences of (thickness (d), lower deg, upper deg)."""
    fig = new_figure(5.2, 4.0)
    ax = fig.subplots()
    for rows, color, label, dz in ((stop, FIT_COLOR, r"$h_{stop}$: a flowing layer slowed down", 0.0),
                                   (start, "k", r"$h_{start}$: a layer at rest tilted", 0.4)):
        first = True
        for h, lo, hi in rows:
            if lo is None or hi is None:
                continue
            ax.plot([lo, hi], [h + dz, h + dz], "-", color=color, lw=3, solid_capstyle="butt",
                    label=label if first else None)
            first = False
    ax.set(xlabel=r"slope $\theta$ (deg): stops or stays at the left end, flows at the right",
           ylabel="layer thickness $h/d$", title="where a layer stops and where it starts")
    ax.legend()
    return fig
