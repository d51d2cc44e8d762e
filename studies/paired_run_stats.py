"""Per-run solver statistics of a paired convergence study, lanes 4 against lanes 1 (issue 30).

The observables' paired test is studies/pool_studies.py; this adds what it does not print, seed by
seed over the seeds both settings ran: sweeps per step, the largest overlap, the steps that hit
max_iterations, wall time per simulated second (the runs' own, not a sitting: the machine was not
kept idle), and the observables' paired differences over the replication's seeds alone.

    python studies/paired_run_stats.py docs/figures/convergence_anderson_paper6_d2k4.json \
        docs/figures/convergence_lanes*_paper6_d2k4_seeds*.json
"""

import argparse
import json

import numpy as np

OBSERVABLES = ("theta_deg", "flowing_thickness_d", "max_surface_speed", "mean_T_flowing")
RUN_STATS = ("mean_sweeps", "max_overlap_over_d", "capped_steps", "wall_s_per_simulated_s")


def _mean_se(d):
    return d.mean(), d.std(ddof=1) / np.sqrt(len(d))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="+", help="study JSON files (convergence_study.py's rows)")
    ap.add_argument("--from-seed", type=int, default=30, help="first seed of the replication")
    a = ap.parse_args(argv)
    by = {}
    for f in a.studies:
        for r in json.load(open(f))["rows"]:
            if r.get("interleave") == 4 and r.get("acceleration") == "anderson" and r.get("domains") == 2:
                by.setdefault((r.get("lanes", 1), r["seed"]), r)
    seeds = sorted(s for (lanes, s) in by if lanes == 4 and (1, s) in by)
    print(f"paired seeds: {len(seeds)} ({seeds[0]}-{seeds[-1]})")
    for key in RUN_STATS:
        one = np.array([by[1, s][key] for s in seeds])
        four = np.array([by[4, s][key] for s in seeds])
        m, se = _mean_se(four - one)
        print(f"{key}: lanes 1 mean {one.mean():.4g} max {one.max():.4g}; lanes 4 mean {four.mean():.4g} "
              f"max {four.max():.4g}; paired difference {m:+.3g} +- {se:.2g}")
    for name, group in ((f"{a.from_seed}-", [s for s in seeds if s >= a.from_seed]), ("all", seeds)):
        if len(group) < 2:
            continue
        for key in OBSERVABLES:
            m, se = _mean_se(np.array([by[4, s][key] - by[1, s][key] for s in group]))
            ratio = abs(m) / se if se > 0 else float("inf")
            print(f"{key}, seeds {name} ({len(group)}): {m:+.4g} +- {se:.2g} ({ratio:.2f} standard errors)")


if __name__ == "__main__":
    main()
