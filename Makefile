# Ragno control stack: set-up, tests, demo. `make help` lists the targets.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
PY := $(BIN)/python
# Debian packages: the AVR toolchain and simavr for the firmware, Mesa EGL for
# offscreen MuJoCo rendering, iproute2 for the multi-host (netns) tests, nftables for their
# lossy link, chromium for the console's browser tests (Playwright drives the system browser).
APT_PACKAGES := gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavrparts1 \
	libelf-dev libegl1 libegl-mesa0 libgl1-mesa-dri iproute2 clang libclang-rt-14-dev chromium \
	avrdude nftables
PYTEST_ARGS ?=

.PHONY: help venv dev apt test test-fast lint proto proto-check demo bench firmware clean

help:
	@echo "make demo    - create .venv, install, run the stack on the simulator"
	@echo "make test    - install test tools (apt packages too, as root) and run every test"
	@echo "make lint    - ruff check and ruff format --check (one formatter, 100 columns)"
	@echo "make proto   - regenerate ragno/msgs from schemas/"
	@echo "make bench   - run the benchmarks under bench/"
	@echo "make firmware - build the AVR firmware images"

$(VENV)/.runtime: requirements.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q --no-deps -e .
	@touch $@

$(VENV)/.dev: $(VENV)/.runtime requirements-dev.txt
	$(BIN)/pip install -q -r requirements-dev.txt
	@touch $@

venv: $(VENV)/.runtime
dev: $(VENV)/.dev

# Installs the Debian packages the tests need when they are missing (as root).
apt:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "apt: installing$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  else echo "apt: missing$$missing (run make test as root, or install them)"; fi; \
	fi

proto: dev
	$(PY) tools/codegen.py

proto-check: dev
	$(PY) tools/codegen.py --check

lint: dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

firmware: apt
	$(MAKE) -C firmware

test: apt dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q $(PYTEST_ARGS); rc=$$?; \
	  if [ $$rc = 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

test-fast: dev
	$(BIN)/pytest -q -m "not slow" $(PYTEST_ARGS)

bench: dev
	@for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

demo: venv
	$(BIN)/ragno demo

clean:
	rm -rf $(VENV) firmware/build .pytest_cache .ruff_cache
