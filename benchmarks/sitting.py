"""Before/after solver timings in one sitting: source trees alternated in rounds, medians reported.

This machine's speed drifts by up to 30 % from one minute to the next (other tenants), so two
codes are only compared when their runs alternate within one sitting.  Each round runs every
(tree, threads, domains, interleave) cell once, as a fresh process of ``time_from_cache.py`` on
the same cached state (``--repeat`` timed runs each); the table gives the median over all runs of
a cell and its range.

    git worktree add --detach /tmp/old OLD_COMMIT
    python benchmarks/sitting.py benchmarks/.cache/flow_7183_*.npz --trees /tmp/old . \
        --cells 1,1,1 1,2,1 2,2,1 2,2,4 --rounds 4 --out sitting.jsonl

A cell is "threads,domains,interleave", "threads,domains,interleave,acceleration" (solver.acceleration,
"none" when left out) or "threads,domains,interleave,acceleration,lanes" (solver.lanes, 1 when left
out).  A tree without the interleave (acceleration) setting is timed with its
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
             repeat: int, warmup: int, acceleration: str = "none", lanes: int = 1) -> dict | None:
    cmd = [sys.executable, str(HERE / "time_from_cache.py"), state, "--threads", str(threads),
           "--domains", str(domains), "--steps", str(steps), "--repeat", str(repeat), "--warmup", str(warmup)]
    # every setting passed, also at its old default: a cached state keeps the configuration it was
    # run with, which a cell must not inherit
    cmd += ["--interleave", str(interleave), "--acceleration", acceleration, "--lanes", str(lanes)]
    env = dict(os.environ, PYTHONPATH=str(tree.resolve()))
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        if any(f"no {k} setting" in p.stderr for k in ("interleave", "acceleration", "lanes")):
            return None
        raise SystemExit(f"{tree}: {' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", help="a flowing state cached by bench_sim.py (.npz)")
    ap.add_argument("--trees", nargs="+", type=Path, required=True, help="source trees (PYTHONPATH) to compare")
    ap.add_argument("--cells", nargs="+", default=["1,1,1", "1,2,1", "2,2,1", "2,2,4"],
                    help='"threads,domains,interleave[,acceleration]" per cell')
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2, help="timed runs per cell and round")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--out", type=Path, required=True, help="JSON lines, one per run of a cell")
    args = ap.parse_args(argv)
    cells = []
    for c in args.cells:
        parts = c.split(",")
        cells.append((int(parts[0]), int(parts[1]), int(parts[2]), parts[3] if len(parts) > 3 else "none",
                      int(parts[4]) if len(parts) > 4 else 1))
    runs: dict = {}
    with args.out.open("a") as out:
        for r in range(args.rounds):
            for tree in args.trees:
                for threads, domains, k, acc, lanes in cells:
                    row = run_cell(tree, args.state, threads, domains, k, args.steps, args.repeat, args.warmup, acc,
                                   lanes)
                    if row is None:
                        continue
                    row.update(tree=str(tree), round=r, cell=f"{threads},{domains},{k},{acc},{lanes}")
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                    runs.setdefault((str(tree), threads, domains, k, acc, lanes), []).append(row)
                    print(f"round {r} {tree} {threads},{domains},{k},{acc},{lanes}: {row['ms_per_step_runs']} ms/step, "
                          f"{row['sweeps']:.1f} sweeps", file=sys.stderr, flush=True)
    print("| tree | threads | domains | interleave | acceleration | lanes | ms/step, median (range) | sweeps/step | "
          "ns per contact update |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (tree, threads, domains, k, acc, lanes), rows in runs.items():
        ms = np.concatenate([r["ms_per_step_runs"] for r in rows])
        sweeps = float(np.mean([r["sweeps"] for r in rows]))
        contacts = float(np.mean([r["contacts"] for r in rows]))
        med = float(np.median(ms))
        print(f"| {tree} | {threads} | {domains} | {k} | {acc} | {lanes} | {med:.2f} ({ms.min():.2f}-{ms.max():.2f}) | "
              f"{sweeps:.1f} | {1e6 * med / (sweeps * contacts):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
