# The README's two commands: `make demo` (the main job) and `make test`. Both bootstrap .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test lint typecheck unit bench clean pyc

# The compiled engine (README, "The compiled engine"): its ahead-of-time module, rebuilt when an
# engine source changes (the module checks its stamp itself and falls back to the JIT when it is
# stale or missing, so a failed build only costs start-up time), then the JIT's cache.
ENGINE_SOURCES := $(wildcard walker_sim/engine/*.py) walker_sim/_dop853_tableau.py
ENGINE_STAMP := walker_sim/engine/__pycache__/make-engine.stamp

venv: $(STAMP) $(ENGINE_STAMP)

$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip setuptools==79.0.1 wheel==0.45.1
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

$(ENGINE_STAMP): $(STAMP) $(ENGINE_SOURCES)
	$(PY) -m walker_sim.engine.aot || echo "walker: no ahead-of-time engine module (the JIT will be used)"
	$(PY) -m walker_sim.engine.warm
	@mkdir -p $(dir $(ENGINE_STAMP)) && touch $(ENGINE_STAMP)

demo: venv pyc
	$(VENV)/bin/walker demo

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: venv
	$(VENV)/bin/mypy

test: venv lint typecheck pyc
	$(PY) -m pytest -q

bench: venv pyc
	$(PY) bench/run.py

# The package's bytecode, written whether or not PYTHONDONTWRITEBYTECODE is set (as in many
# containers, and on this project's machines): without it every process compiles some 35 of its
# modules again, 40-50 ms of each start of `walker` and of every node. Only stale files are redone.
pyc: venv
	$(PY) -m compileall -q walker_sim walker_analysis walker_control

clean:
	rm -rf build install log .pytest_cache .mypy_cache .ruff_cache
