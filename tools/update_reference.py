"""The committed reference of a short quick-drum run, which the test suite reproduces bit for bit.

tests/data/reference/quick_drum.json holds, for the run below with each domain count (1 and 2),
the SHA-256 of the final positions, velocities and spins (float64 bytes), of the whole
trajectory, the final step and time, and the coarse-grained fields' K, nu* and slope.
tests/reliability/test_reference.py runs it again in fresh processes on 1 and 2 threads
(``--one``) and requires every number equal.

A deliberate change of the physics, the solver or the coarse-graining changes them: then
regenerate the reference and commit it with the change::

    python tools/update_reference.py            # every run in a fresh process; writes the file

It refuses to write when the 1- and 2-thread runs of a domain count differ (results must not
depend on the thread count).  ``--one --domains D --threads T --json OUT`` does one run in
this process and writes what it measured (what the test calls).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO / "tests" / "data" / "reference" / "quick_drum.json"

# The quick drum made short: 200 beads in an 8 cm drum at 30 rpm, dt 2 ms: 100 settling steps,
# 150 transient steps and 15 frames over 150 steps, a few seconds per run on one core.
OVERRIDES = {
    "drum.diameter": 0.08, "drum.rpm": 30.0, "beads.count": 200, "solver.dt": 0.002, "solver.tolerance": 0.01,
    "protocol.settle_time": 0.2, "protocol.transient_turns": 0.15, "protocol.record_turns": 0.15,
    "protocol.frames": 15,
}
DOMAINS = (1, 2)
THREADS = (1, 2)
KEYS = ("final_state_sha256", "trajectory_sha256", "final_step", "final_time", "frames", "K", "nu_star",
        "theta_deg")


def config(domains: int, threads: int):
    from drumflow.sim import preset, with_overrides

    return with_overrides(preset("quick"), **OVERRIDES, **{"solver.domains": domains, "solver.threads": threads})


def _sha(*arrays) -> str:
    import numpy as np

    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    return h.hexdigest()


def one_run(domains: int, threads: int, workdir: Path) -> dict:
    """Simulate and analyse the reference run in this process; what the reference records."""
    import numpy as np

    from drumflow import pipeline
    from drumflow.io import read_checkpoint, read_trajectory

    cfg = config(domains, threads)
    run = workdir / f"reference_d{domains}_t{threads}.h5"
    quiet = lambda msg: None  # noqa: E731
    pipeline.simulate_to_file(cfg, run, force=True, log=quiet)
    ck = read_checkpoint(run)
    traj = read_trajectory(run)
    h = hashlib.sha256()
    for fr in traj.frames():
        h.update(np.int64(fr.step).tobytes() + np.float64(fr.time).tobytes())
        h.update(_sha(fr.position, fr.velocity, fr.angular_velocity).encode())
    fields, result = pipeline.analyze_files([run], workdir / f"reference_d{domains}_t{threads}.nc", force=True,
                                            log=quiet)
    return {
        "domains": domains, "threads": threads, "config": json.loads(cfg.to_json()),
        "final_state_sha256": _sha(ck.arrays["position"], ck.arrays["velocity"], ck.arrays["spin"]),
        "trajectory_sha256": h.hexdigest(), "final_step": int(ck.attrs["step"]),
        "final_time": float(ck.attrs["time"]), "frames": int(traj.n_frames),
        "K": float(result.K), "nu_star": float(result.nu_star), "theta_deg": float(fields.theta_deg),
    }


def run_fresh(domains: int, threads: int, workdir: Path) -> dict:
    """one_run in a fresh Python process (numba threads as asked)."""
    out = workdir / f"one_d{domains}_t{threads}.json"
    env = dict(os.environ, NUMBA_NUM_THREADS=str(max(THREADS)), OMP_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE")
    p = subprocess.run([sys.executable, __file__, "--one", "--domains", str(domains), "--threads", str(threads),
                        "--json", str(out), "--workdir", str(workdir)], capture_output=True, text=True, env=env,
                       cwd=REPO)
    if p.returncode != 0:
        raise SystemExit(f"update_reference: the run with {domains} domain(s) on {threads} thread(s) failed:\n"
                         f"{p.stderr[-3000:]}")
    return json.loads(out.read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", action="store_true", help="one run in this process (with --domains, --threads, --json)")
    ap.add_argument("--domains", type=int, choices=DOMAINS, default=2)
    ap.add_argument("--threads", type=int, choices=THREADS, default=1)
    ap.add_argument("--json", type=Path, help="--one: write the run's numbers here")
    ap.add_argument("--workdir", type=Path, help="where the runs' files go (default: a temporary directory)")
    ap.add_argument("--out", type=Path, default=REFERENCE, help=f"the reference file (default {REFERENCE})")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        workdir = args.workdir or Path(tmp)
        if args.one:
            got = one_run(args.domains, args.threads, workdir)
            text = json.dumps(got, indent=1)
            if args.json:
                args.json.write_text(text)
            else:
                print(text)
            return 0
        runs = {}
        for d in DOMAINS:
            got = [run_fresh(d, t, workdir) for t in THREADS]
            for other in got[1:]:
                diff = [k for k in KEYS if other[k] != got[0][k]]
                if diff:
                    raise SystemExit(f"update_reference: {d} domain(s): {THREADS[0]} and {other['threads']} threads "
                                     f"differ in {', '.join(diff)}; results must not depend on the thread count "
                                     "(nothing written)")
            cfg = got[0]["config"]
            cfg["solver"].pop("threads", None)  # the runs do not depend on it
            runs[str(d)] = {**{k: got[0][k] for k in KEYS}, "config": cfg}
    from drumflow import __version__

    ref = {
        "about": "quick-drum reference run, reproduced bit for bit by tests/reliability/test_reference.py; "
                 "regenerate deliberately with: python tools/update_reference.py",
        "drumflow_version": __version__,
        "overrides": OVERRIDES,
        "runs": runs,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(ref, indent=1) + "\n")
    print(f"wrote {args.out}: " + "; ".join(f"{d} domain(s): final state {r['final_state_sha256'][:12]}..., "
                                          f"K = {r['K']!r}, nu* = {r['nu_star']!r}, theta = {r['theta_deg']!r}"
                                          for d, r in runs.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
