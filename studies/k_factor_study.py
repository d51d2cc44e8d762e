"""Why K differs from the paper's: K of the paper drum at 6 rpm under each choice, one at a time.

The baseline is drumflow's default: dt 1e-3 s, NLGS tolerance 1e-3, one transient turn,
400 frames over one turn, end-of-step velocities, the paper's temperature (cell mean
subtracted), square cells of 1 d, EOS cells 2 d below the surface and 2 d from the wall,
weights = samples per cell, at least 10 samples per cell.  Each row changes one choice:

    time step (2e-3, 6e-3 s), recorded velocity (end of step / step mean), temperature
    (paper / local), EOS bands (0, 1, 2, 4 d), weights, minimum count, frames per turn,
    one turn / a quarter, packings, cell size (0.5, 1, 2 d), the window of
    X = -T/(z cos theta), and the form of the fit (linear; with a curvature term; the
    high-density law P = K nu*^2 T/(nu* - nu) with P from the measured nu).

    python studies/k_factor_study.py simulate --out RUNS          # the extra 6 rpm runs (~20 min, 2 cores)
    python studies/k_factor_study.py analyze --base SWEEP/rpm6/run00.h5 --runs RUNS \
        --json docs/data/k_factors.json --figures docs/figures

``simulate`` makes RUNS/dt0.002_seed0.h5, RUNS/dt0.006_seed0.h5 and RUNS/dt0.001_seed1.h5
(the paper protocol at 6 rpm; resumable).  ``analyze`` writes the table (JSON and markdown
on stdout) and two figures: K against the X window, and the EOS residuals of the linear fit.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RUNS = {"dt0.002_seed0": (2e-3, 0), "dt0.006_seed0": (6e-3, 0), "dt0.001_seed1": (1e-3, 1)}
# dt 6e-3 s overlaps by 0.46 d (0.51 d_min): past the runtime guard's default 0.5 d_min, raised here
GUARD = {"dt0.006_seed0": 0.9}


def simulate(out: Path, threads: int | None) -> None:
    from drumflow import pipeline
    from drumflow.sim import preset, with_overrides

    out.mkdir(parents=True, exist_ok=True)
    for name, (dt, seed) in RUNS.items():
        path = out / f"{name}.h5"
        cfg = with_overrides(preset("paper"), **{"drum.rpm": 6.0, "solver.dt": dt, "seed": seed,
                                                 "solver.threads": threads,
                                                 "solver.guard_overlap": GUARD.get(name)})
        if pipeline.run_is_complete(path):
            print(f"{path}: complete", file=sys.stderr)
            continue
        print(f"== {path}", file=sys.stderr, flush=True)
        try:
            pipeline.simulate_to_file(cfg, path, resume=path.exists(), progress=True)
        except Exception as exc:  # a diverging run is a result here: record it and go on
            (out / f"{name}.failed").write_text(f"{type(exc).__name__}: {exc}\n")
            print(f"{path}: {exc}", file=sys.stderr)


# -- analysis --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Subset:
    """A Run-like view of frames start:stop:stride of a trajectory file."""

    run: object
    start: int = 0
    stop: int | None = None
    stride: int = 1

    @property
    def drum(self):
        return self.run.drum

    @property
    def diameter(self):
        return self.run.diameter

    @property
    def n_frames(self):
        return len(range(self.run.n_frames)[slice(self.start, self.stop, self.stride)])

    def frames(self):
        return self.run.frames(self.start, self.stop, self.stride)


def _fields(paths, *, velocity="end", temperature="paper", cell=1.0, start=0, stop=None, stride=1):
    from drumflow.coarse import coarse_grain
    from drumflow.io import read_trajectory

    runs = [Subset(read_trajectory(p, velocity=velocity), start, stop, stride) for p in paths]
    return coarse_grain(runs, temperature=temperature, cell=cell, snapshot_frame=None)


def _cells(fields, surface_d=2.0, wall_d=2.0, min_count=10):
    from drumflow.closure.eos import EOSExclusion, eos_mask

    m = eos_mask(fields, EOSExclusion(surface_d=surface_d, wall_d=wall_d, min_count=min_count))
    Z = np.broadcast_to(fields.z[:, None], fields.T.shape)
    return m & (Z < 0), Z


def _fit(fields, mask, Z, weights="count"):
    from drumflow.closure.eos import fit_eos

    w = np.asarray(fields.count, float)[mask] if weights == "count" else None
    f = fit_eos(fields.T[mask], Z[mask], fields.nu[mask], w, theta_deg=fields.theta_deg)
    return {"K": f.K, "K_err": f.K_err, "nu_star": f.nu_star, "nu_star_err": f.nu_star_err,
            "n_cells": f.n_cells}


def eos_row(fields, label, factor, **band):
    weights = band.pop("weights", "count")
    mask, Z = _cells(fields, **band)
    try:
        row = _fit(fields, mask, Z, weights)
    except Exception as exc:  # too few cells in a narrow window: say so in the table
        row = {"K": math.nan, "K_err": math.nan, "nu_star": math.nan, "nu_star_err": math.nan,
               "n_cells": int(mask.sum()), "note": str(exc)}
    return {"factor": factor, "setting": label, **row}


def window_rows(fields):
    """K fitted in windows of X = -T/(z cos theta), and on the flowing / static cells alone."""
    mask, Z = _cells(fields)
    X = -fields.T / (Z * math.cos(math.radians(fields.theta_deg)))
    rows = []
    edges = [0.0, 0.002, 0.005, 0.01, 0.02, 0.05, np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = mask & (X >= lo) & (X < hi)
        rows.append(_safe_fit(fields, m, Z, "window", f"{lo:g} <= X < {hi:g}", x_lo=lo, x_hi=hi))
    for name, ph in (("flowing cells", 1), ("static cells", 0)):
        rows.append(_safe_fit(fields, mask & (fields.phase == ph), Z, "window", name))
    for lo in (0.005, 0.02):
        rows.append(_safe_fit(fields, mask & (X >= lo), Z, "window", f"X >= {lo:g}", x_lo=lo, x_hi=np.inf))
    return rows


def _safe_fit(fields, m, Z, factor, label, **extra):
    try:
        row = _fit(fields, m, Z)
    except Exception as exc:
        row = {"K": math.nan, "K_err": math.nan, "nu_star": math.nan, "nu_star_err": math.nan,
               "n_cells": int(m.sum()), "note": str(exc)}
    return {"factor": factor, "setting": label, **row, **{k: float(v) for k, v in extra.items()}}


def form_rows(fields):
    """The linear form against a curvature term and the high-density law with the measured P."""
    mask, Z = _cells(fields)
    cos_t = math.cos(math.radians(fields.theta_deg))
    X = fields.T[mask] / (Z[mask] * cos_t)          # <= 0
    y = fields.nu[mask]
    w = np.asarray(fields.count, float)[mask]
    rows = []
    # linear and quadratic weighted least squares in X
    for deg, name in ((1, "linear nu = nu* + K nu* X"), (2, "quadratic nu = nu* + K nu* X + c X^2")):
        A = np.vander(X, deg + 1, increasing=True)
        Aw = A * w[:, None]
        beta = np.linalg.solve(A.T @ Aw, Aw.T @ y)
        r = y - A @ beta
        s2 = float(np.sum(w * r * r) / (len(y) - deg - 1))
        cov = s2 * np.linalg.inv(A.T @ Aw)
        K = beta[1] / beta[0]
        g = np.array([-beta[1] / beta[0] ** 2, 1.0 / beta[0]] + [0.0] * (deg - 1))
        rows.append({"factor": "form", "setting": name, "K": float(K),
                     "K_err": float(np.sqrt(g @ cov @ g)), "nu_star": float(beta[0]),
                     "nu_star_err": float(np.sqrt(cov[0, 0])), "n_cells": int(len(y)),
                     "coefficients": [float(b) for b in beta], "chi2_red": s2,
                     "curvature_t": float(beta[2] / np.sqrt(cov[2, 2])) if deg == 2 else None})
    # high-density law with the pressure of the measured column: P(z) = cos(theta) int_z^0 nu dz'
    nu_col = np.where(np.isfinite(fields.nu), fields.nu, 0.0)
    dz = float(abs(fields.z[1] - fields.z[0]))
    order = np.argsort(fields.z)[::-1]                 # from the surface down
    P = np.empty_like(nu_col)
    P[order] = np.cumsum(nu_col[order], axis=0) * dz * cos_t
    P = P - 0.5 * nu_col * dz * cos_t                  # cell-centred
    Pm = P[mask]
    # nu = nu* - K nu*^2 T / P : linear in Y = T / P with intercept nu* and slope -K nu*^2
    Y = fields.T[mask] / Pm
    A = np.column_stack([np.ones_like(Y), Y])
    Aw = A * w[:, None]
    beta = np.linalg.solve(A.T @ Aw, Aw.T @ y)
    r = y - A @ beta
    s2 = float(np.sum(w * r * r) / (len(y) - 2))
    cov = s2 * np.linalg.inv(A.T @ Aw)
    K = -beta[1] / beta[0] ** 2
    g = np.array([2 * beta[1] / beta[0] ** 3, -1.0 / beta[0] ** 2])
    rows.append({"factor": "form", "setting": "high-density law, P from the measured nu", "K": float(K),
                 "K_err": float(np.sqrt(g @ cov @ g)), "nu_star": float(beta[0]),
                 "nu_star_err": float(np.sqrt(cov[0, 0])), "n_cells": int(len(y)), "chi2_red": s2})
    return rows, (X, y, w)


def figures(fields, windows, residual_data, out_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drumflow import paper

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    rows = [r for r in windows if "x_lo" in r and "x_hi" in r and np.isfinite(r["K"]) and r["x_hi"] < np.inf]
    mid = [math.sqrt(max(r["x_lo"], 5e-4) * r["x_hi"]) for r in rows]
    ax.errorbar(mid, [r["K"] for r in rows], yerr=[r["K_err"] for r in rows], fmt="o", color="C0",
                label="K fitted in a window of X")
    ax.set_xscale("log")
    ax.axhline(paper.paper_K(6.0), color="k", ls="--", lw=1, label=f"paper, 6 rpm (K = {paper.paper_K(6.0)})")
    ax.set_xlabel(r"$X = -T/(z\cos\theta)$ window centre")
    ax.set_ylabel("K")
    ax.legend(frameon=False, fontsize=8)
    ax.set_title("Paper drum, 6 rpm: K depends on the window", fontsize=9)
    written += _save(fig, out_dir / "k_vs_window_6rpm")

    X, y, w = residual_data
    A = np.column_stack([np.ones_like(X), X])
    beta = np.linalg.solve(A.T @ (A * w[:, None]), (A * w[:, None]).T @ y)
    r = y - A @ beta
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.5, 3.4))
    a1.scatter(-X, y, s=3, c="C0", alpha=0.5)
    xs = np.linspace(0, (-X).max(), 50)
    a1.plot(xs, beta[0] - beta[1] * xs, "k-", lw=1, label=f"linear fit K = {beta[1] / beta[0]:.2f}")
    a1.set_xlabel(r"$-T/(z\cos\theta)$")
    a1.set_ylabel(r"$\nu$")
    a1.legend(frameon=False, fontsize=8)
    bins = np.quantile(-X, np.linspace(0, 1, 16))
    idx = np.clip(np.digitize(-X, bins) - 1, 0, len(bins) - 2)
    mean_r = [np.average(r[idx == k], weights=w[idx == k]) if np.any(idx == k) else np.nan
              for k in range(len(bins) - 1)]
    a2.scatter(-X, r, s=3, c="C1", alpha=0.4)
    a2.plot(0.5 * (bins[1:] + bins[:-1]), mean_r, "k-o", ms=3, lw=1, label="binned mean residual")
    a2.axhline(0, color="0.5", lw=0.8)
    a2.set_xscale("symlog", linthresh=1e-3)
    a2.set_xlabel(r"$-T/(z\cos\theta)$")
    a2.set_ylabel("residual of the linear fit")
    a2.legend(frameon=False, fontsize=8)
    written += _save(fig, out_dir / "eos_residuals_6rpm")
    return written


def _save(fig, stem: Path) -> list[str]:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    paths = [str(stem.with_suffix(f".{ext}")) for ext in ("png", "pdf")]
    for p in paths:
        fig.savefig(p, dpi=150)
    plt.close(fig)
    return paths


def analyze(base: Path, runs: Path, json_out: Path | None, fig_dir: Path | None) -> dict:
    from drumflow import paper, pipeline
    from drumflow.io import read_trajectory

    rows = []
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    log("baseline fields")
    f0 = _fields([base])
    rows.append(eos_row(f0, "baseline (dt 1e-3, seed 0, 400 frames / turn)", "baseline"))
    # time step
    for name in ("dt0.002_seed0", "dt0.006_seed0"):
        p = runs / f"{name}.h5"
        if (runs / f"{name}.failed").exists():
            rows.append({"factor": "time step", "setting": name, "K": math.nan,
                         "note": (runs / f"{name}.failed").read_text().strip()})
            continue
        if not pipeline.run_is_complete(p):
            rows.append({"factor": "time step", "setting": name, "K": math.nan, "note": "run missing or unfinished"})
            continue
        log(name)
        summ = json.loads(read_checkpoint_summary(p))
        r = eos_row(_fields([p]), f"dt {RUNS[name][0]:g} s", "time step")
        r["max_overlap_over_d"] = summ.get("max_overlap_over_d")
        r["mean_overlap_over_d"] = summ.get("mean_overlap_over_d")
        rows.append(r)
    # velocity: needs a trajectory with both velocities (seed 1)
    p1 = runs / "dt0.001_seed1.h5"
    if pipeline.run_is_complete(p1):
        log("velocity (seed 1)")
        f1 = _fields([p1])
        rows.append(eos_row(f1, "end of step (seed 1)", "velocity"))
        rows.append(eos_row(_fields([p1], velocity="step_mean"), "step mean = displacement / dt (seed 1)",
                            "velocity"))
        rows.append(eos_row(f1, "seed 1 alone", "packings"))
        log("both packings")
        rows.append(eos_row(_fields([base, p1]), "seeds 0 + 1 merged", "packings"))
    log("temperature, cells, frames")
    rows.append(eos_row(_fields([base], temperature="local"), "local (mean interpolated at the bead)",
                        "temperature"))
    for b in (0.0, 1.0, 4.0):
        rows.append(eos_row(f0, f"surface band {b:g} d (wall 2 d)", "EOS cells", surface_d=b))
    for b in (0.0, 1.0, 4.0):
        rows.append(eos_row(f0, f"wall band {b:g} d (surface 2 d)", "EOS cells", wall_d=b))
    for b in (0.5, 4.0):
        rows.append(eos_row(f0, f"both bands {b:g} d", "EOS cells", surface_d=b, wall_d=b))
    rows.append(eos_row(f0, "equal weights", "EOS cells", weights="equal"))
    for mc in (1, 100, 1000):
        rows.append(eos_row(f0, f"min count {mc}", "EOS cells", min_count=mc))
    n = read_trajectory(base).n_frames
    for stride in (4, 10):
        rows.append(eos_row(_fields([base], stride=stride), f"{n // stride} frames over the turn",
                            "statistics"))
    rows.append(eos_row(_fields([base], stop=n // 4), f"first quarter turn ({n // 4} frames)", "statistics"))
    rows.append(eos_row(_fields([base], start=n // 4, stop=n // 2), "second quarter turn", "statistics"))
    for cell in (0.5, 2.0):
        rows.append(eos_row(_fields([base], cell=cell), f"cell {cell:g} d", "cell size"))
    windows = window_rows(f0)
    forms, residual_data = form_rows(f0)
    rows += windows + forms
    result = {"preset": "paper", "rpm": 6.0, "theta_deg": f0.theta_deg, "n_frames": f0.n_frames,
              "paper": {"K": paper.paper_K(6.0), "nu_star": paper.NU_STAR}, "rows": rows}
    if fig_dir is not None:
        result["figures"] = figures(f0, windows, residual_data, fig_dir)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=1, default=float))
    print("| factor | setting | K | nu* | cells |")
    print("|---|---|---|---|---|")
    for r in rows:
        K = f"{r['K']:.2f} +- {r['K_err']:.2f}" if np.isfinite(r.get("K", np.nan)) else "n/a"
        nu = f"{r['nu_star']:.4f}" if np.isfinite(r.get("nu_star", np.nan)) else "n/a"
        print(f"| {r['factor']} | {r['setting']} | {K} | {nu} | {r.get('n_cells', '')} |")
    return result


def read_checkpoint_summary(path) -> str:
    from drumflow.io import read_checkpoint

    ck = read_checkpoint(path)
    s = ck.attrs.get("summary") if ck is not None else None
    return s if isinstance(s, str) else json.dumps(s or {})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("simulate")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--threads", type=int, default=None)
    a = sub.add_parser("analyze")
    a.add_argument("--base", type=Path, required=True, help="the 6 rpm member of the paper sweep")
    a.add_argument("--runs", type=Path, required=True, help="the directory of 'simulate'")
    a.add_argument("--json", type=Path, default=None)
    a.add_argument("--figures", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.what == "simulate":
        simulate(args.out, args.threads)
    else:
        analyze(args.base, args.runs, args.json, args.figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
