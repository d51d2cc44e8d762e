"""The layers of drumflow, checked on its import graph (tests/layers.py: an ``ast`` walk that counts
imports inside functions too), and no import cycle between its modules.

From the bottom: the containers and the error; the stages sim, coarse, closure and plots, each on
its own (they exchange the containers, never import each other); stats, which runs the closure on
parts of the data, above the closure; io (and the configuration hash and presets it stamps files
with) beside stats, independent of it; then the pipeline, which joins stages and files; the sweep;
the CLI; and the package root, which re-exports the entry points. docs/api.md, "Layers", states the
rule; CONTRIBUTING.md says where a new module goes.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import drumflow
from tests.layers import Layer, cycles, import_graph, layer_of, violations

LAYERS = (
    Layer("containers", 0, ("drumflow.errors", "drumflow._version", "drumflow._deprecation", "drumflow.closure_results",
                            "drumflow.types",
                            "drumflow._faults", "drumflow._atomic", "drumflow._numba_cache",
                            "drumflow._threading_layer", "drumflow._differences", "drumflow.paper",
                            "drumflow.geometry")),
    Layer("sim", 1, ("drumflow.sim",)),
    Layer("coarse", 1, ("drumflow.coarse",)),
    Layer("closure", 1, ("drumflow.closure",)),
    Layer("plots", 1, ("drumflow.plots",)),
    Layer("stats", 2, ("drumflow.stats",)),
    Layer("io", 2, ("drumflow.io", "drumflow._config_hash", "drumflow.presets")),
    Layer("pipeline", 3, ("drumflow.pipeline",)),
    Layer("sweep", 4, ("drumflow.sweep",)),
    Layer("cli", 5, ("drumflow.cli",)),
    Layer("api", 6, ("drumflow",)),
)

# The deprecated aliases of what moved to drumflow.stats (one release, CHANGELOG "Deprecated"): each may
# import drumflow.stats, a layer above the closure; nothing else in the closure may.
MOVED_TO_STATS = ("drumflow.closure", "drumflow.closure.spread", "drumflow.closure.steady", "drumflow.closure.trends",
                  "drumflow.closure.scatter_growth", "drumflow.closure.scatter", "drumflow.closure.statistics",
                  *(f"drumflow.closure.statistics.{m}" for m in ("blocking", "correlation", "floor", "scatter",
                                                                  "subsets")))
ALLOWED = {m: "drumflow.stats" for m in MOVED_TO_STATS}

ROOT = Path(drumflow.__file__).parent


@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT)


def test_drumflow_keeps_its_layers(graph):
    assert violations(graph, LAYERS, ALLOWED) == []


def test_only_the_deprecated_aliases_import_stats_from_the_closure(graph):
    found = violations(graph, LAYERS)
    assert found and all(" (closure -> stats: a layer above)" in v for v in found), found
    assert {v.split(" imports ")[0].split(": ")[-1] for v in found} <= set(MOVED_TO_STATS)


def test_drumflow_has_no_import_cycle(graph):
    assert cycles(graph) == []


def test_the_bottom_imports_nothing_above_it(graph):
    for module in ("drumflow.errors", "drumflow._version", "drumflow._deprecation"):
        assert graph[module] == [], module
    low = {m for m in graph if layer_of(m, LAYERS).rank == 0}
    assert {e.target for m in low for e in graph[m]} <= low


def test_the_walk_reads_relative_late_and_dotted_imports(graph):
    # io stamps files with the version from drumflow._version, not from the package root
    assert {"drumflow._version"} <= {e.target for e in graph["drumflow.io.fields"]}
    assert "drumflow" not in {e.target for m, es in graph.items() if m.startswith("drumflow.io") for e in es}
    # the pipeline's stages are imported inside its functions
    assert {"drumflow.coarse", "drumflow.closure"} <= {e.target for e in graph["drumflow.pipeline"]}


# --------------------------------------------------------------------------- the checker can fail

FIXTURE_LAYERS = (
    Layer("base", 0, ("pkg.types",)),
    Layer("sim", 1, ("pkg.sim",)),
    Layer("closure", 1, ("pkg.closure",)),
    Layer("io", 2, ("pkg.io",)),
    Layer("api", 3, ("pkg",)),
)


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    """A package ``pkg`` under tmp_path with these files (relative path -> source)."""
    for rel, text in files.items():
        f = tmp_path / "pkg" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return tmp_path / "pkg"


GOOD = {
    "__init__.py": "from .sim import run\nfrom .closure import fit\n",
    "types.py": "import numpy as np\n",
    "sim/__init__.py": "from .run import run\n",
    "sim/run.py": "from ..types import np\n\ndef run():\n    return np\n",
    "closure/__init__.py": "from pkg.closure.core import fit\n",
    "closure/core.py": "from pkg import types\n\ndef fit():\n    return types\n",
    "io/__init__.py": "from .. import sim, closure\n",
}


def test_a_fixture_that_keeps_its_layers_passes(tmp_path):
    graph = import_graph(_package(tmp_path, GOOD))
    assert violations(graph, FIXTURE_LAYERS) == [] and cycles(graph) == []
    assert {e.target for e in graph["pkg.io"]} == {"pkg.sim", "pkg.closure"}


@pytest.mark.parametrize("where, bad, says", [
    # a stage imports another stage, inside a function (a late import)
    ("closure/core.py", "\ndef late():\n    from ..sim.run import run\n    return run\n",
     "pkg.closure.core imports pkg.sim.run (closure -> sim: an independent layer)"),
    # a stage imports io, at module level, absolutely
    ("sim/run.py", "\nimport pkg.io\n", "pkg.sim.run imports pkg.io (sim -> io: a layer above)"),
    # the bottom imports the package root (the version, say)
    ("types.py", "\nfrom . import __version__\n", "pkg.types imports pkg (base -> api: a layer above)"),
])
def test_a_bad_import_in_a_fixture_is_reported(tmp_path, where, bad, says):
    files = dict(GOOD)
    files[where] += bad
    found = violations(import_graph(_package(tmp_path, files)), FIXTURE_LAYERS)
    assert len(found) == 1 and says in found[0], found
    assert f"{where}:" in found[0].replace("\\", "/")  # names the file and line


def test_an_import_cycle_in_a_fixture_is_reported(tmp_path):
    files = dict(GOOD)
    files["types.py"] += "\ndef late():\n    from .results import R\n    return R\n"
    files["results.py"] = "from .types import np\nR = np\n"  # types -> results -> types
    graph = import_graph(_package(tmp_path, files))
    assert cycles(graph) == [["pkg.results", "pkg.types"]]


def test_a_module_in_no_layer_is_reported(tmp_path):
    files = dict(GOOD)
    files["other/__init__.py"] = ""
    layers = tuple(la for la in FIXTURE_LAYERS if la.name != "api")
    found = violations(import_graph(_package(tmp_path, files)), layers)
    assert "pkg: in no layer (add it to the layer table)" in found
    assert "pkg.other: in no layer (add it to the layer table)" in found
