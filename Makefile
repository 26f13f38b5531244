# a1_brax: `make demo` sets everything up and evaluates a trained policy (video, plots);
# `make test` runs the test suite. Both create the virtual environment if it is missing.
# `make wheel-check` builds the wheel and runs its console scripts from a fresh environment.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TASK ?= forward
PROFILE ?=
SET ?=
EPISODES ?= 100
CHECKPOINT ?=
TASKS ?= forward backward turn_cw turn_ccw
SEEDS ?= 0

.PHONY: venv test wheel-check demo train train-batch distill eval bench notebook clean

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	touch $@

venv: $(VENV)/.installed

test: $(VENV)/.installed
	$(PY) -m pytest

wheel-check:
	PYTHON=$(PYTHON) bash .ci/wheel_check.sh

demo: $(VENV)/.installed
	$(PY) -m a1_brax.demo --task $(TASK)

train: $(VENV)/.installed
	$(PY) -m a1_brax.train --task $(TASK) $(if $(PROFILE),--profile $(PROFILE)) $(foreach s,$(SET),--set $(s))

train-batch: $(VENV)/.installed
	$(PY) -m a1_brax.batch --tasks $(TASKS) --seeds $(SEEDS) $(if $(PROFILE),--profile $(PROFILE)) $(foreach s,$(SET),--set $(s))

distill: $(VENV)/.installed
	$(PY) -m a1_brax.distill --profile $(or $(PROFILE),distill) $(foreach s,$(SET),--set $(s))

# The task's shipped policy, or CHECKPOINT=runs/... (eval names the valid tasks and policies).
eval: $(VENV)/.installed
	$(PY) -m a1_brax.eval --task $(TASK) $(if $(CHECKPOINT),--checkpoint $(CHECKPOINT)) --episodes $(EPISODES) --compare-paper

bench: $(VENV)/.installed
	$(PY) experiments/bench.py

notebook: $(VENV)/.installed
	$(PY) -m pip install -q -e ".[notebook]"
	$(VENV)/bin/jupyter lab experiments/explore.ipynb

clean:
	rm -rf runs/smoke .pytest_cache
