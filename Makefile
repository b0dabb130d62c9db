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
ENV := source ./env.sh &&

.PHONY: setup build test demo bench-deps clean

setup: $(VENV_STAMP)

$(VENV_STAMP): tooling/requirements.txt tooling/setup_workspace.sh tooling/rewrite_wheel_paths.py
	tooling/setup_workspace.sh

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(SOURCES)
	$(ENV) colcon build --symlink-install --event-handlers console_cohesion- summary+ 2>&1 | grep -v "doesn't contain any 'local_setup" ; \
	  test "$${PIPESTATUS[0]}" -eq 0
	touch $@

test: build
	$(ENV) tooling/run_tests.sh

demo: build
	$(ENV) tooling/run_demo.sh "$(SCENARIO)" "$(ROBOTS)"

bench-deps: $(VENV_STAMP)
	$(ENV) pip install --disable-pip-version-check -q -r tooling/requirements-bench.txt

clean:
	rm -rf build install log
