"""Before/after solver timings in one sitting: source trees alternated in rounds, medians reported.

This machine's speed drifts by up to 30 % from one minute to the next (other tenants), so two
codes are only compared when their runs alternate within one sitting.  Each round runs every
(tree, threads, domains, interleave) cell once, as a fresh process of ``time_from_cache.py`` on
the same cached state (``--repeat`` timed runs each); the table gives the median over all runs of
a cell and its range.

    git worktree add --detach /tmp/old OLD_COMMIT
    python benchmarks/sitting.py benchmarks/.cache/flow_7183_*.npz --trees /tmp/old . \
        --cells 1,1,1 1,2,1 2,2,1 2,2,4 --rounds 4 --out sitting.jsonl

With ``--probe`` the machine itself is asked before and after each run what 2 threads give over one
on work that shares no data and keeps the floating-point units busy (``thread_probe.py --kernel
throughput``): a solver's thread scaling is then read against what the machine allowed in the same
minute.

With ``--split-us X`` a parallel region is timed before and after each run (``parallel_overhead.py``), and
the table is given again for the runs with both below X and both above: on a virtual machine whose two
cores move between placements (near: sharing a cache; apart: 2-3x the cost of a region) the codes are
then compared placement by placement.

A cell is "threads,domains,interleave", "threads,domains,interleave,acceleration" (solver.acceleration,
"none" when left out) or "threads,domains,interleave,acceleration,lanes" (solver.lanes, 1 when left
out), then ",interfaces" (solver.interfaces, "one" when left out) and ",min_stretch" (Solver.MIN_STRETCH,
the solver's when left out).  A tree without the interleave (acceleration) setting is timed with its
own sweep for interleave 1 (acceleration "none") and skipped otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def run_cell(tree: Path, state: str, threads: int, domains: int, interleave: int, steps: int,
             repeat: int, warmup: int, acceleration: str = "none", lanes: int = 1, interfaces: str = "one",
             min_stretch: int | None = None) -> dict | None:
    cmd = [sys.executable, str(HERE / "time_from_cache.py"), state, "--threads", str(threads),
           "--domains", str(domains), "--steps", str(steps), "--repeat", str(repeat), "--warmup", str(warmup)]
    # every setting passed, also at its old default: a cached state keeps the configuration it was
    # run with, which a cell must not inherit
    cmd += ["--interleave", str(interleave), "--acceleration", acceleration, "--lanes", str(lanes),
            "--interfaces", interfaces]
    if min_stretch is not None:
        cmd += ["--min-stretch", str(min_stretch)]
    env = dict(os.environ, PYTHONPATH=str(tree.resolve()))
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        if any(f"no {k} setting" in p.stderr for k in ("interleave", "acceleration", "lanes", "interfaces")):
            return None
        raise SystemExit(f"{tree}: {' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def region_cost() -> float:
    """Microseconds per parallel region of 2 threads now (parallel_overhead.py): on a virtual machine
    whose two cores move between placements, it tells them apart (issue 30, seventh session: about
    0.85 us with the two sharing an L3 cache, 2.2 us apart)."""
    return _probe("parallel_overhead.py", ["--threads", "2", "--regions", "5000", "--repeat", "3"],
                  "us_per_region_median")


def machine_two_over_one() -> float:
    """What 2 threads give over one on this machine now, on work that shares no data and keeps the core's
    floating-point units busy (thread_probe.py's throughput kernel): 2 on two free cores, less while the
    second virtual core shares its core's units with other work (issue 30, ninth session: 1.0-1.6x in
    some minutes), which no code can win back."""
    return _probe("thread_probe.py", ["--kernel", "throughput", "--repeat", "5"], "two_over_one")


def _probe(script: str, args: list[str], key: str) -> float:
    """Field ``key`` of the last JSON line that benchmarks/``script`` prints, run with ``args`` in a fresh
    process."""
    p = subprocess.run([sys.executable, str(HERE / script), *args], capture_output=True, text=True, check=True)
    return float(json.loads(p.stdout.strip().splitlines()[-1])[key])


def by_placement(runs: dict, cut: float) -> tuple[dict, dict]:
    """The runs of each cell split by the cost of a parallel region around them: (near, apart), those
    with both probes below ``cut`` us and those with both at or above it (a run whose placement
    changed between the probes is in neither)."""
    near = {key: [r for r in rows if max(r["region_us_before"], r["region_us_after"]) < cut]
            for key, rows in runs.items()}
    apart = {key: [r for r in rows if min(r["region_us_before"], r["region_us_after"]) >= cut]
             for key, rows in runs.items()}
    return near, apart


def _table(runs: dict, title: str | None = None) -> None:
    if title:
        print(f"\n{title}\n")
    probed = any("machine_two_over_one_before" in r for rows in runs.values() for r in rows)
    print("| tree | threads | domains | interleave | acceleration | lanes[,interfaces,min stretch] | "
          "ms/step, median (range) | runs | sweeps/step | ns per contact update |"
          + (" machine's 2 threads / 1, median (range) |" if probed else ""))
    print("|---|---|---|---|---|---|---|---|---|---|" + ("---|" if probed else ""))
    for (tree, threads, domains, k, acc, lanes), rows in runs.items():
        if not rows:
            continue
        ms = np.concatenate([r["ms_per_step_runs"] for r in rows])
        sweeps = float(np.mean([r["sweeps"] for r in rows]))
        contacts = float(np.mean([r["contacts"] for r in rows]))
        med = float(np.median(ms))
        line = (f"| {tree} | {threads} | {domains} | {k} | {acc} | {lanes} | {med:.2f} "
                f"({ms.min():.2f}-{ms.max():.2f}) | {ms.size} | {sweeps:.1f} | {1e6 * med / (sweeps * contacts):.2f} |")
        if probed:
            m = np.array([r[f"machine_two_over_one_{w}"] for r in rows for w in ("before", "after")])
            line += f" {np.median(m):.2f} ({m.min():.2f}-{m.max():.2f}) |"
        print(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--trees", nargs="+", type=Path, required=True, help="source trees (PYTHONPATH) to compare")
    ap.add_argument("--cells", nargs="+", default=["1,1,1", "1,2,1", "2,2,1", "2,2,4"],
                    help='"threads,domains,interleave[,acceleration[,lanes[,interfaces[,min stretch]]]]" per cell; '
                         'a suffix "@0+2" runs the cell only on those trees (their places in --trees)')
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2, help="timed runs per cell and round")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--out", type=Path, required=True, help="JSON lines, one per run of a cell")
    ap.add_argument("--split-us", type=float, default=None,
                    help="time a parallel region before and after each run (region_cost) and give the table "
                         "also for the runs with both below and both above this many microseconds")
    ap.add_argument("--probe", action="store_true",
                    help="measure what 2 threads give over one on work that shares no data before and after each "
                         "run (machine_two_over_one), a column of the tables")
    args = ap.parse_args(argv)
    cells = []
    only: list = []  # per cell, the places of the trees it runs on (None: all)
    for c in args.cells:
        spec, _, on = c.partition("@")
        parts = spec.split(",")
        cells.append((int(parts[0]), int(parts[1]), int(parts[2]), parts[3] if len(parts) > 3 else "none",
                      int(parts[4]) if len(parts) > 4 else 1, parts[5] if len(parts) > 5 else "one",
                      int(parts[6]) if len(parts) > 6 else None))
        only.append({int(k) for k in on.split("+")} if on else None)
        if on and not only[-1] <= set(range(len(args.trees))):
            ap.error(f"--cells {c}: the trees are 0..{len(args.trees) - 1}")
    runs: dict = {}
    with args.out.open("a") as out:
        for r in range(args.rounds):
            for place, tree in enumerate(args.trees):
                for (threads, domains, k, acc, lanes, faces, stretch), on in zip(cells, only):
                    if on is not None and place not in on:
                        continue
                    before = region_cost() if args.split_us is not None else None
                    probe_before = machine_two_over_one() if args.probe else None
                    row = run_cell(tree, args.state, threads, domains, k, args.steps, args.repeat, args.warmup, acc,
                                   lanes, faces, stretch)
                    if row is None:
                        continue
                    # the cell as given: the interfaces and stretch floor only when set (older tables' keys)
                    extra = f",{faces}" if faces != "one" or stretch is not None else ""
                    extra += f",{stretch}" if stretch is not None else ""
                    lanes_key = f"{lanes}{extra}"
                    row.update(tree=str(tree), round=r, cell=f"{threads},{domains},{k},{acc},{lanes_key}")
                    if before is not None:
                        row.update(region_us_before=before, region_us_after=region_cost())
                    if probe_before is not None:
                        row.update(machine_two_over_one_before=probe_before,
                                   machine_two_over_one_after=machine_two_over_one())
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                    runs.setdefault((str(tree), threads, domains, k, acc, lanes_key), []).append(row)
                    print(f"round {r} {tree} {threads},{domains},{k},{acc},{lanes_key}: "
                          f"{row['ms_per_step_runs']} ms/step, "
                          f"{row['sweeps']:.1f} sweeps", file=sys.stderr, flush=True)
    _table(runs)
    if args.split_us is not None:
        near, apart = by_placement(runs, args.split_us)
        _table(near, f"Runs with a parallel region below {args.split_us} us before and after (the two cores near):")
        _table(apart, f"Runs with a parallel region of {args.split_us} us or more before and after "
                      "(the two cores apart):")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
