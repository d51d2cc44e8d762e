# Two entry points that work on a fresh machine with only Python and pip.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-site test-fast slow lint docs bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,lint,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/drumflow reproduce --preset quick --out demo_out --force

# pytest-xdist workers of make test and make test-fast (CI has 2 cores; tests/conftest.py)
WORKERS ?= 2

test: $(STAMP)  # CI's full run: the unit tests and the integration tier (CONTRIBUTING.md)
	$(PY) -m pytest -q -n $(WORKERS)

test-site: $(STAMP)  # the docs site built with its tutorial and gallery executed (sphinx -W), about 70 s; CI runs it
	$(PY) -m pytest -q -m site tests/docs/test_site.py

test-fast: $(STAMP)  # the unit tests only, for the edit-test loop (tests/conftest.py lists the integration tier)
	$(PY) -m pytest -q -n $(WORKERS) -m 'not slow and not integration'

slow: $(STAMP)
	$(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(PY) -m ruff check .

docs: $(STAMP)  # the documentation site in docs/_build/html; a warning or a failing tutorial cell fails it
	$(VENV)/bin/sphinx-build -W --keep-going -q -b html docs docs/_build/html

bench: $(STAMP)
	$(PY) benchmarks/bench_sim.py --preset paper
	$(PY) benchmarks/bench_coarse.py

clean:  # also numba's cache of compiled kernels beside the sources (README, "Troubleshooting")
	rm -rf $(VENV) demo_out .pytest_cache docs/_build docs/jupyter_execute
	find drumflow -path '*/__pycache__/*' \( -name '*.nbi' -o -name '*.nbc' \) -delete
