"""The test tiers (CONTRIBUTING.md): ``make test-fast`` runs the unit tests, ``make test`` (CI) also
the integration tier marked here, ``make slow`` the long physics runs (``@pytest.mark.slow``).

The unit tests are the tests of one package or module (tests/<stage>/, tests/test_<module>.py);
the integration tier runs the stages together or the world outside the process: the pipeline,
the CLI and the sweep end to end, the reliability tests (kills, fuzzing, the reference run), the
docs site and its tutorial, dask clusters, the scripts, and the few unit tests that take minutes.
One list here rather than marks spread over the files; a listed node that matches nothing fails
the collection of the whole suite, so that a renamed test cannot silently move to the fast tier.
"""

from __future__ import annotations

import os

# ``make test`` runs the suite on two pytest-xdist workers, each with numba kernels on two OpenMP
# threads: threads that spin while they wait would take the cores from the other worker's (a
# settling 10-20 times slower), so the tests' threads sleep while they wait.  Set before any
# OpenMP runtime loads; a value of the caller's is kept.  Benchmarks are not run from here.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import pytest  # noqa: E402

INTEGRATION = (
    # the stages together, the CLI and the sweep end to end (tiny simulations in subprocesses)
    "tests/test_pipeline.py",
    "tests/cli",
    "tests/sweep",                                                      # dask schedulers, SLURM scripts, kills
    "tests/reliability",                                                # kills, fuzzing, the reference run
    "tests/docs",                                                       # the site, the tutorial, the data pages
    "tests/studies",
    "tests/test_scripts_smoke.py",                                      # benchmarks/, studies/, tools/
    # the slow ones of the unit test folders
    "tests/io/test_h5md.py::test_sigkill_midway_leaves_a_valid_file",   # kills a writer
    "tests/sim/test_validation.py",                                     # physics validation, minutes
    "tests/sim/test_interleave.py::test_interleaved_and_straight_sweeps_reach_the_same_frictionless_solution",
    "tests/sim/test_interleave.py::test_interleaved_sweep_is_thread_independent_and_changes_the_order",
    "tests/sim/test_pile.py::test_settled_pile_stays_at_rest_when_converged",
    "tests/plots/test_report.py::test_report_one_speed",                # whole reports
    "tests/plots/test_report.py::test_report_several_speeds_with_failed_newton_and_no_snapshot",
)


def pytest_collection_modifyitems(config, items):
    seen = set()
    for item in items:
        for node in INTEGRATION:
            if item.nodeid == node or item.nodeid.startswith((node + "::", node + "[", node + "/")):
                item.add_marker(pytest.mark.integration)
                seen.add(node)
    # only when the whole default suite is collected: then every entry must still name a test
    if config.getoption("file_or_dir") in ([], ["tests"]) and not config.getoption("keyword"):
        missing = [n for n in INTEGRATION if n not in seen]
        if missing:
            raise pytest.UsageError(f"tests/conftest.py INTEGRATION names no test: {', '.join(missing)}")
