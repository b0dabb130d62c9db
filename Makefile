# The two commands: `make demo` and `make test` (see README).
# Every target runs inside the project environment (env.sh).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
VENV_STAMP := .venv/.requirements.stamp
BUILD_STAMP := install/.formation_build.stamp
# Every file under src/ that git would track (caches such as .hypothesis/ are ignored).
SOURCES := $(wildcard $(shell git ls-files --cached --others --exclude-standard src 2>/dev/null || find src -type f)) colcon.meta
SCENARIO ?= door_opens
ROBOTS ?= 3
DEMO_ARGS ?=        # extra launch arguments, e.g. DEMO_ARGS=filter:=joint
ENV := source ./env.sh &&

.PHONY: setup build test demo bench-deps clean

setup: $(VENV_STAMP)

$(VENV_STAMP): tooling/requirements.txt tooling/setup_workspace.sh tooling/rewrite_wheel_paths.py
	tooling/setup_workspace.sh

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(SOURCES)
	$(ENV) colcon build --symlink-install --event-handlers console_cohesion- summary+ 2>&1 | grep -v "doesn't contain any 'local_setup" ; \
	  test "$${PIPESTATUS[0]}" -eq 0
	# This machine's environment sets PYTHONDONTWRITEBYTECODE, so without this every node start would
	# compile the packages' sources again (symlink install: they are imported from src/); measured
	# 0.47-0.55 s -> 0.27-0.33 s for the follower's imports under load (README "Reliability").
	env -u PYTHONDONTWRITEBYTECODE .venv/bin/python -m compileall -q src tooling > /dev/null
	touch $@

test: build
	$(ENV) tooling/run_tests.sh

demo: build
	$(ENV) tooling/run_demo.sh "$(SCENARIO)" "$(ROBOTS)" $(DEMO_ARGS)

# Soak benchmark (issue 8, README "Soak run"): loop_250m driven round and round for SOAK_MINUTES of sim
# time with SOAK_ROBOTS robots, every node's RSS sampled; not part of `make test` (~1.5-2 wall min per sim min).
SOAK_MINUTES ?= 30
SOAK_ROBOTS ?= 5
.PHONY: soak
soak: build
	$(ENV) python tooling/soak.py --minutes "$(SOAK_MINUTES)" --robots "$(SOAK_ROBOTS)" --results-dir "$${RESULTS_DIR:-results/soak}"

bench-deps: $(VENV_STAMP)
	$(ENV) pip install --disable-pip-version-check -q -r tooling/requirements-bench.txt

clean:
	rm -rf build install log
