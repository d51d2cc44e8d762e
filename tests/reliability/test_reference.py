"""Reference regression: a short quick-drum run reproduced bit for bit in fresh processes.

tests/data/reference/quick_drum.json (written by scripts/update_reference.py) holds, per domain
count, the SHA-256 of the final positions, velocities and spins and of the whole trajectory, the
final step and time, and the fields' K, nu* and slope.  Each (domains, threads) run here is a new
Python process (numba kernels from the cache, nothing shared with this one).  A deliberate change
of the physics, the solver or the coarse-graining changes them: regenerate the reference with
``python scripts/update_reference.py`` and commit it with the change.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from drumflow import pipeline

from ._util import REPO

SCRIPT = REPO / "scripts" / "update_reference.py"
REFERENCE = REPO / "tests" / "data" / "reference" / "quick_drum.json"
HOW = ("if the change is deliberate, regenerate the reference with 'python scripts/update_reference.py' "
       "and commit tests/data/reference/quick_drum.json with it")


@pytest.fixture(scope="module")
def reference():
    assert REFERENCE.exists(), f"{REFERENCE} is missing: {HOW}"
    return json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("domains", [1, 2])
def test_reference_run_is_reproduced_bit_for_bit(reference, domains, threads, tmp_path):
    out = tmp_path / "got.json"
    # numba's OpenMP threads wait passively: on a loaded machine, spinning threads slow a 2-thread run 10x
    env = dict(os.environ, NUMBA_NUM_THREADS="2", OMP_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE")
    p = subprocess.run([sys.executable, str(SCRIPT), "--one", "--domains", str(domains), "--threads", str(threads),
                        "--json", str(out), "--workdir", str(tmp_path)], capture_output=True, text=True, env=env,
                       cwd=REPO, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(out.read_text())
    want = reference["runs"][str(domains)]
    assert got["config"]["solver"]["domains"] == domains and got["config"]["solver"]["threads"] == threads
    changed = pipeline.config_differences(want["config"], got["config"])
    assert not changed, f"the reference run's configuration changed ({changed}); {HOW}"
    for key in ("final_state_sha256", "trajectory_sha256", "final_step", "final_time", "frames"):
        assert got[key] == want[key], (f"{domains} domain(s), {threads} thread(s): the trajectory changed: {key} = "
                                       f"{got[key]!r}, the reference has {want[key]!r}; {HOW}; otherwise it is a "
                                       "regression of the simulation")
    for key in ("K", "nu_star", "theta_deg"):
        assert got[key] == want[key], (f"{domains} domain(s), {threads} thread(s): the fields changed: {key} = "
                                       f"{got[key]!r}, the reference has {want[key]!r} (same trajectory); {HOW}; "
                                       "otherwise it is a regression of the coarse-graining or the closure")
