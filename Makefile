# Two entry points that work on a fresh machine with only Python and pip.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test slow lint docs bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,lint,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/drumflow reproduce --preset quick --out demo_out --force

test: $(STAMP)
	$(PY) -m pytest -q

slow: $(STAMP)
	$(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(PY) -m ruff check .

docs: $(STAMP)  # the documentation site in docs/_build/html; a warning or a failing tutorial cell fails it
	$(VENV)/bin/sphinx-build -W --keep-going -q -b html docs docs/_build/html

bench: $(STAMP)
	$(PY) benchmarks/bench_sim.py --preset paper
	$(PY) benchmarks/bench_coarse.py

clean:
	rm -rf $(VENV) demo_out .pytest_cache docs/_build docs/jupyter_execute
