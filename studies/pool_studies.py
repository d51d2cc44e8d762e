"""Pool the runs of several convergence studies (studies/convergence_study.py) by setting.

Groups the rows of the given study.json files by (criterion, dt, tolerance, domains, interleave, and
the acceleration when not "none")
and prints, per group, the mean and standard deviation over packings of the slope, flowing-layer
thickness, surface speed and flowing T.  Settings named by --same (e.g. every sweep order at the
default tolerance) are then tested for a common mean (one-way ANOVA, scipy.stats.f_oneway) and
pooled into one reference whose per-run standard deviation is the noise; every other group is
shown against that reference in units of the noise of one run and of the standard error of its
mean.

    python studies/pool_studies.py docs/figures/convergence_tol_paper6.json runs/*/study.json \\
        --same "impulse,0.001,0.001,*,*"

``--paired A B`` also compares two groups seed by seed (the same packings run both ways), and the
solver's figures of the runs (sweeps per step, largest overlap, capped steps, wall time) where the
rows hold them.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
from pathlib import Path

import numpy as np

KEYS = ("theta_deg", "flowing_thickness_d", "max_surface_speed", "mean_T_flowing")
# the solver's own figures of a run, compared seed by seed under --paired where both groups' rows hold
# them (wall time: the runs' own, not a sitting's)
RUN_STATS = ("mean_sweeps", "max_overlap_over_d", "capped_steps", "wall_s_per_simulated_s")


def _group(row) -> str:
    """'criterion,dt,tolerance,domains,interleave', ',ACCELERATION' when the run used one, and
    ',lanesL' when the sweep solved L contacts at once (solver.lanes)."""
    key = ",".join(str(x) for x in (row.get("criterion", "impulse"), row["dt"], row["tolerance"],
                                     row.get("domains", 1), row.get("interleave", 1)))
    acceleration = row.get("acceleration", "none")  # rows written before the field ran none
    key = key if acceleration == "none" else f"{key},{acceleration}"
    lanes = row.get("lanes", 1)  # rows written before the field ran one at a time
    return key if lanes == 1 else f"{key},lanes{lanes}"


def main(argv=None) -> int:
    from scipy.stats import f_oneway

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="+", type=Path)
    ap.add_argument("--same", default="impulse,0.001,0.001,*,*",
                    help="glob over 'criterion,dt,tolerance,domains,interleave' of the groups to pool")
    ap.add_argument("--paired", nargs=2, metavar=("A", "B"), default=None,
                    help="two groups (e.g. 'impulse,0.001,0.001,2,1' 'impulse,0.001,0.001,2,4') compared seed by "
                         "seed: mean of B - A over the seeds both ran, paired t-test and Welch's test")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    groups: dict[str, list[dict]] = {}
    for path in args.studies:
        for row in json.loads(path.read_text())["rows"]:
            row.setdefault("domains", 1)  # studies written before the field was recorded ran 1 domain
            groups.setdefault(_group(row), []).append(row)
    print("group (criterion,dt,tol,domains,interleave) | runs | " + " | ".join(KEYS))
    for g, rows in sorted(groups.items()):
        cells = []
        for k in KEYS:
            v = np.array([r[k] for r in rows])
            cells.append(f"{v.mean():.4g} +- {v.std(ddof=1):.2g}" if v.size > 1 else f"{v.mean():.4g}")
        print(f"{g} | {len(rows)} | " + " | ".join(cells))
    same = [g for g in groups if fnmatch.fnmatch(g, args.same)]
    if not same:
        print(f"no group matches --same {args.same}", file=sys.stderr)
        return 2
    out = {"pooled_groups": same, "anova_p": {}, "reference": {}, "others": {}}
    print(f"\npooled reference: {', '.join(same)}")
    pooled = [r for g in same for r in groups[g]]
    for k in KEYS:
        samples = [np.array([r[k] for r in groups[g]]) for g in same if len(groups[g]) > 1]
        p = float(f_oneway(*samples).pvalue) if len(samples) > 1 else float("nan")
        v = np.array([r[k] for r in pooled])
        out["anova_p"][k] = p
        out["reference"][k] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)), "runs": int(v.size)}
        print(f"  {k}: mean {v.mean():.4g}, noise of one run {v.std(ddof=1):.3g} ({v.size} runs); "
              f"common mean across the pooled groups: ANOVA p = {p:.2f}")
    for g, rows in sorted(groups.items()):
        if g in same:
            continue
        cells = {}
        for k in KEYS:
            v = np.array([r[k] for r in rows])
            ref = out["reference"][k]
            diff = v.mean() - ref["mean"]
            se = ref["sd"] * np.sqrt(1.0 / v.size + 1.0 / ref["runs"])
            cells[k] = {"difference": float(diff), "in_noise_of_one_run": float(diff / ref["sd"]),
                        "in_standard_errors": float(diff / se), "runs": int(v.size)}
        out["others"][g] = cells
        print(f"{g} ({len(rows)} runs) minus the reference: " + ", ".join(
            f"{k} {c['difference']:+.3g} ({c['in_noise_of_one_run']:+.1f} noise, {c['in_standard_errors']:+.1f} s.e.)"
            for k, c in cells.items()))
    if args.paired:
        out["paired"] = _paired(groups, *args.paired)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


def _paired(groups: dict, a: str, b: str) -> dict:
    """Group b minus group a over the seeds both ran: the packing (seed) is shared, so a paired
    test removes the packing-to-packing part of the noise that the pooled comparison carries."""
    from scipy.stats import ttest_ind, ttest_rel

    for g in (a, b):
        if g not in groups:
            raise SystemExit(f"pool_studies: error: --paired: no group {g!r} (groups: {', '.join(sorted(groups))})")
    by_a = {r["seed"]: r for r in groups[a]}
    by_b = {r["seed"]: r for r in groups[b]}
    seeds = sorted(set(by_a) & set(by_b))
    if len(seeds) < 2:
        raise SystemExit(f"pool_studies: error: --paired: groups {a!r} and {b!r} share {len(seeds)} seed(s), need 2")
    res = {"a": a, "b": b, "seeds": seeds, "keys": {}}
    print(f"\n{b} minus {a}, seed by seed ({len(seeds)} seeds):")
    for k in KEYS:
        va = np.array([by_a[s][k] for s in seeds])
        vb = np.array([by_b[s][k] for s in seeds])
        d = vb - va
        se = float(d.std(ddof=1) / np.sqrt(d.size))
        p_paired = float(ttest_rel(vb, va).pvalue)
        p_welch = float(ttest_ind(vb, va, equal_var=False).pvalue)
        res["keys"][k] = {"difference": float(d.mean()), "standard_error": se, "paired_p": p_paired,
                          "welch_p": p_welch, "correlation_by_seed": float(np.corrcoef(va, vb)[0, 1])}
        print(f"  {k}: {d.mean():+.4g} +- {se:.2g} (paired t-test p = {p_paired:.3f}; Welch p = {p_welch:.3f})")
    stats = [k for k in RUN_STATS if all(k in by_a[s] and k in by_b[s] for s in seeds)]
    if stats:
        print("  the solver, seed by seed:")
        res["run_stats"] = {}
    for k in stats:
        va = np.array([by_a[s][k] for s in seeds])
        vb = np.array([by_b[s][k] for s in seeds])
        d = vb - va
        se = float(d.std(ddof=1) / np.sqrt(d.size))
        res["run_stats"][k] = {"mean_a": float(va.mean()), "max_a": float(va.max()), "mean_b": float(vb.mean()),
                               "max_b": float(vb.max()), "difference": float(d.mean()), "standard_error": se}
        print(f"  {k}: {a} mean {va.mean():.4g} max {va.max():.4g}; {b} mean {vb.mean():.4g} max {vb.max():.4g}; "
              f"difference {d.mean():+.3g} +- {se:.2g}")
    return res


if __name__ == "__main__":
    raise SystemExit(main())
