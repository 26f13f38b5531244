# a1_brax: `make demo` sets everything up and evaluates a trained policy (video, plots);
# `make test` runs the test suite. Both create the virtual environment if it is missing.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TASK ?= forward
PROFILE ?=
SET ?=
EPISODES ?= 100
CHECKPOINT ?= $(or $(wildcard policies/$(TASK).msgpack),$(lastword $(sort $(wildcard runs/$(TASK)-*))))

ALL_TASKS := $(filter-out base,$(basename $(notdir $(wildcard configs/*.toml))))
TASKS ?= forward backward turn_cw turn_ccw
SEEDS ?= 0

.PHONY: venv test demo train train-batch distill eval bench notebook clean

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	touch $@

venv: $(VENV)/.installed

test: $(VENV)/.installed
	$(PY) -m pytest

demo: $(VENV)/.installed
	$(PY) -m a1_brax.demo --task $(TASK)

train: $(VENV)/.installed
	$(PY) -m a1_brax.train --task $(TASK) $(if $(PROFILE),--profile $(PROFILE)) $(foreach s,$(SET),--set $(s))

train-batch: $(VENV)/.installed
	$(PY) -m a1_brax.batch --tasks $(TASKS) --seeds $(SEEDS) $(if $(PROFILE),--profile $(PROFILE)) $(foreach s,$(SET),--set $(s))

distill: $(VENV)/.installed
	$(PY) -m a1_brax.distill --profile $(or $(PROFILE),distill) $(foreach s,$(SET),--set $(s))

eval: $(VENV)/.installed
	@$(if $(filter $(TASK),$(ALL_TASKS)),,echo "unknown task '$(TASK)'; valid tasks: $(ALL_TASKS)" && exit 2)
	@test -n "$(CHECKPOINT)" || (echo "no policy for $(TASK): train one (make train TASK=$(TASK)) or pass CHECKPOINT=..." && exit 2)
	$(PY) -m a1_brax.eval --task $(TASK) --checkpoint $(CHECKPOINT) --episodes $(EPISODES) --compare-paper

bench: $(VENV)/.installed
	$(PY) experiments/bench.py

notebook: $(VENV)/.installed
	$(PY) -m pip install -q -e ".[notebook]"
	$(VENV)/bin/jupyter lab experiments/explore.ipynb

clean:
	rm -rf runs/smoke .pytest_cache
