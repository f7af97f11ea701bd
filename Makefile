# Everything installs and builds itself: `make demo` and `make test` work on a
# fresh machine with python3 (3.10-3.13), cmake and a C++ compiler.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV := .venv
STAMPS := .stamps
PACKAGES := handoff_msgs src/handoff_core handoff_ros hander_grasp_planner receiver_grasp_planner \
            arm_motion_planner jaco_sim_driver handoff_executive handoff_bringup
SOURCES := $(shell find $(PACKAGES) config -type f -not -path '*/__pycache__/*' 2>/dev/null)
ENV := . scripts/env.sh &&

.PHONY: setup build test soak demo bench evaluate lint format clean
setup: $(STAMPS)/build

$(STAMPS)/venv: requirements.txt scripts/venv_hook.sh
	@mkdir -p $(STAMPS)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt
	grep -q venv_hook $(VENV)/bin/activate || \
	  { echo "# venv_hook"; cat scripts/venv_hook.sh; } >> $(VENV)/bin/activate
	touch $@

$(STAMPS)/build: $(STAMPS)/venv $(SOURCES)
	$(ENV) flock $(STAMPS)/build.lock colcon build --base-paths $(PACKAGES) \
	  --event-handlers console_direct- summary+ \
	  --cmake-args -DPython3_EXECUTABLE="$$VIRTUAL_ENV/bin/python" -DBUILD_TESTING=OFF
	$(ENV) flock $(STAMPS)/build.lock python -m handoff_core.kernels --warm
	touch $@

build: setup

test: setup
	$(ENV) scripts/run_tests.sh

# The full soak and hostile-input counts (make test runs the quick ones); prints the figures.
soak: setup
	$(ENV) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST HANDOFF_SOAK_REQUESTS=1000 \
	  HANDOFF_SOAK_EXECUTIONS=200 HANDOFF_HOSTILE_EXAMPLES=100 python -m pytest tests/soak \
	  tests/nodes/test_hostile_input.py tests/nodes/test_hostile_load.py -q -p no:cacheprovider

demo: setup
	$(ENV) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python -m handoff_bringup.handoff_demo

# `make bench BENCH="hander ik"` runs only those sections (python -m benchmarks --help).
BENCH ?=
bench: setup
	$(ENV) python -m benchmarks $(BENCH)

# The full protocol of thesis Chapter 5 (6 objects x ranks 1-6 x seeds 1-3, thesis and
# baseline: 216 executed handoffs), then Figs 5.1-5.3 (annealing traces of 6 objects x
# 3 seeds, Algorithm 1 timed against n and K, alone in one process); results in
# $(EVAL_OUT)/ (a stopped run resumes), report rewritten to docs/evaluation.md and
# docs/figures/, its data copied to docs/evaluation/ (`handoff report --results
# $(EVAL_OUT) --docs docs` redoes it; from docs/evaluation it lacks the pair renders,
# whose plan files stay in $(EVAL_OUT)/plans).
EVAL_OUT ?= evaluation
evaluate: setup
	$(ENV) python -m handoff_core.cli evaluate --seeds 1,2,3 --ranks 1-6 \
	  --methods thesis,baseline --workers 2 --out $(EVAL_OUT) --no-report --verbose
	$(ENV) python -m handoff_core.cli evaluate-planning --out $(EVAL_OUT) --docs docs --verbose
	mkdir -p docs/evaluation && cp $(EVAL_OUT)/results.jsonl $(EVAL_OUT)/runs.jsonl \
	  $(EVAL_OUT)/planning.jsonl docs/evaluation/

lint: $(STAMPS)/venv
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check .

format: $(STAMPS)/venv
	$(VENV)/bin/ruff format . && $(VENV)/bin/ruff check --fix .

clean:
	rm -rf build install log $(STAMPS)
