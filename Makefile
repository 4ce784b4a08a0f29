# Two commands on a fresh Debian 12 / Python 3.11 machine: `make demo` and `make test`.
# Each creates .venv (with everything in requirements*.txt) when it is missing or stale.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# `make test` runs the suite in two parts: first the tests that compute in simulated time, a pytest-xdist
# worker per core; then those that start ROS nodes or worker pools of their own (marker `exclusive`,
# test/conftest.py) in one process, with the cores to themselves (docs/performance.md). Both parts run; it
# fails if either fails.
# `make test PYTEST_ARGS=...` runs pytest once with those arguments instead.
PYTEST_ARGS ?=

.PHONY: all demo test bench model venv clean
all: test

venv: $(STAMP)

$(STAMP): requirements.txt requirements-test.txt setup.py package.xml
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { \
	  echo "python3-venv is missing; installing it with apt-get"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@# --no-compile: a module is byte-compiled when first imported, not every module of every wheel up front
	$(PY) -m pip install -q --no-compile -r requirements.txt -r requirements-test.txt
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m dmp_obstacle_avoidance.control
	$(PY) -m dmp_obstacle_avoidance.sim
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/dmp-oa demo

model: $(STAMP)
	$(VENV)/bin/dmp-oa make-model

test: $(STAMP)
ifeq ($(strip $(PYTEST_ARGS)),)
	@$(PY) -m pytest -m "not exclusive" -n auto --dist loadfile; shared=$$?; \
	  $(PY) -m pytest -m exclusive; exclusive=$$?; \
	  echo "make test: the part on a worker per core exited $$shared, the part with the cores to itself $$exclusive"; \
	  [ $$shared -eq 0 ] || exit $$shared; exit $$exclusive
else
	$(PY) -m pytest $(PYTEST_ARGS)
endif

BENCH_STAMP := $(VENV)/.bench-installed
$(BENCH_STAMP): $(STAMP) requirements-bench.txt
	@# open3d's wheel links libusb-1.0, which a minimal Debian 12 lacks
	@ldconfig -p | grep -q libusb-1.0 || { echo "libusb-1.0-0 is missing (open3d needs it); installing it with apt-get"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; }
	$(PY) -m pip install -q -r requirements-bench.txt
	@touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	@for b in bench/bench_*.py; do echo "# $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf build install log out .pytest_cache
