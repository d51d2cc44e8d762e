"""Reference regression: a short quick-drum run reproduced in fresh processes, its trajectory bit for bit.

tests/data/reference/quick_drum.json (written by tools/update_reference.py) holds, per domain
count, the SHA-256 of the final positions, velocities and spins and of the whole trajectory, the
final step and time, and the fields' K, nu* and slope.  Each (domains, threads) run here is a new
Python process (numba kernels from the cache, nothing shared with this one).  A deliberate change
of the physics, the solver or the coarse-graining changes them: regenerate the reference with
``python tools/update_reference.py`` and commit it with the change.

What is exact and what is not: the simulator promises its trajectory bit for bit on any CPU and
thread count (its kernels fix the order of every floating-point operation), so the hashes, steps
and times are compared exactly.  K, nu* and the slope are not promised exact across machines: the
slope is a least-squares line (numpy.polyfit, LAPACK), the analysis origin and the drum centre on
the analysis axes are BLAS dot products (they place the Voronoi cells at the wall: nu, q, psi),
the EOS fit is BLAS products and a LAPACK solve; which kernel BLAS picks (FMA or not, SIMD width,
blocking) depends on the CPU, and moves the last digits.  They are compared to FIELDS_RTOL below.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from drumflow import pipeline

from ._util import REPO

SCRIPT = REPO / "tools" / "update_reference.py"
REFERENCE = REPO / "tests" / "data" / "reference" / "quick_drum.json"
# Relative tolerance of K, nu* and the slope against the reference (made on another CPU).
# Measured on the reference of the plain sweeps (before solver.acceleration = "anderson" became
# the default and the reference was regenerated; its numbers differ, the argument does not):
# the same trajectory analysed on one AMD EPYC with OpenBLAS's kernels forced to
# Prescott, Nehalem, Sandybridge, Haswell/Zen (OPENBLAS_CORETYPE) gives K = 2.30726302366037 ...
# 2.30726302366048 (2-domain run; reference, another CPU: 2.307263023660417), a spread of 5e-14
# relative, about 250 ulps; nu* moves by 1e-15, the slope not at all; 1 or 2 BLAS threads change
# nothing.  Expected from the conditioning: the kernels change nu by 2e-15 relative at most (psi
# and q by 1e-15 absolute; vx, T not at all); the weighted EOS fit nu = nu* + S X has
# cond(sqrt(W) A) ~ 160 (96 cells, X in [-0.038, -0.002]), so S, nu* and K = S / nu* move by at
# most ~160 x (a few 1e-15), i.e. < 1e-12.  1e-9 leaves three orders of margin for other BLAS/LAPACK builds (MKL,
# Accelerate, another LAPACK SVD in polyfit) and is far below a real change: dropping one of the 15
# frames moves K by 4 %, scaling one frame's velocities by 1 + 1e-6 moves it by 9e-8 (the 1- and
# 2-domain runs differ by 9 %); and the trajectory itself is compared exactly.
FIELDS_RTOL = 1e-9
HOW = ("if the change is deliberate, regenerate the reference with 'python tools/update_reference.py' "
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
    for key in ("K", "nu_star", "theta_deg"):  # through BLAS/LAPACK: within FIELDS_RTOL (see there)
        assert got[key] == pytest.approx(want[key], rel=FIELDS_RTOL, abs=0), (
            f"{domains} domain(s), {threads} thread(s): the fields changed: {key} = {got[key]!r}, the reference "
            f"has {want[key]!r} (relative difference {abs(got[key] / want[key] - 1):.2g} > {FIELDS_RTOL:g}; same "
            f"trajectory); {HOW}; otherwise it is a regression of the coarse-graining or the closure")
