# terrasim_ros developer entry points.  `make demo` runs the simulator demo,
# `make test` runs the test suite.  Both create .venv on first use.
#
# This file is one of the two places (the other is test/conftest.py) that keep
# DDS traffic on this machine: every ROS process started from here runs with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a private random ROS_DOMAIN_ID and a
# UDP-on-loopback Fast DDS profile.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
VENV_ABS := $(abspath $(VENV))
STAMP := $(VENV)/.terrasim-installed
PY := $(VENV)/bin/python

export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c 'import random; print(random.randint(1, 232))')
export ROS_DOMAIN_ID
export FASTRTPS_DEFAULT_PROFILES_FILE := $(abspath config/fastdds_udp_localhost.xml)
export FASTDDS_DEFAULT_PROFILES_FILE := $(FASTRTPS_DEFAULT_PROFILES_FILE)
export AMENT_PREFIX_PATH := $(VENV_ABS)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export HOME ?= $(abspath .)
export ROS_LOG_DIR ?= $(abspath build/ros_log)
export MPLBACKEND := Agg

.PHONY: all install test test-compat demo demo-predictive bench-predictive bench clean colcon-check

all: test

$(STAMP): setup.py requirements.txt requirements-ros.txt requirements-test.txt \
		requirements-interfaces.txt tools/build_interfaces.sh $(wildcard interfaces/*/*.txt interfaces/*/*/*)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip setuptools wheel
	$(PY) -m pip install --quiet -r requirements-ros.txt -r requirements.txt -r requirements-test.txt \
	  -r requirements-interfaces.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	# tf2_msgs and simulation_interfaces are not on PyPI: build them into the venv.
	tools/build_interfaces.sh $(VENV)
	# compile and cache the engine's numba kernels now, not in the first test or node start
	$(PY) -m terrasim_ros.core.warmup
	@touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	@echo "ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) ROS_AUTOMATIC_DISCOVERY_RANGE=$(ROS_AUTOMATIC_DISCOVERY_RANGE)"
	$(PY) -m pytest test -q $(PYTEST_ARGS)

# The same suite (less the slow tests) on CPython 3.12 with numpy 1.26, as on
# Ubuntu 24.04 with ROS 2 Jazzy, in its own venv.  Skipped, with one line,
# where no python3.12 is found.
COMPAT_PYTHON ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /root/.pyenv/versions/3.12*/bin/python3.12; do $$p -c 'import sys' >/dev/null 2>&1 && { echo $$p; break; }; done)
test-compat:
	@if [ -z "$(COMPAT_PYTHON)" ]; then echo "test-compat: no python3.12 found, skipped"; else \
	  PIP_CONSTRAINT=$(abspath .ci/numpy1-constraints.txt) $(MAKE) --no-print-directory test \
	    VENV=.venv-compat PYTHON=$(COMPAT_PYTHON) PYTEST_ARGS='-m "not slow"'; fi

demo: $(STAMP)
	$(VENV)/bin/terrasim demo --out out/demo

# Predictive display through a 2.56 s round trip (simulator, relays, predictor nodes).
demo-predictive: $(STAMP)
	$(VENV)/bin/terrasim demo predictive --out out/predictive

bench-predictive: $(STAMP)
	$(PY) bench/predictive.py

bench: $(STAMP)
	$(PY) bench/dynamics.py
	$(PY) bench/terramechanics.py
	$(PY) bench/step.py
	$(PY) bench/step.py --batch 64
	$(PY) bench/node.py

# Build and test with colcon, as a ROS 2 workspace would (uses the venv's colcon).
colcon-check: $(STAMP)
	rm -rf build/colcon_ws && mkdir -p build/colcon_ws/src
	ln -s $(abspath .) build/colcon_ws/src/terrasim_ros
	cd build/colcon_ws && source $(VENV_ABS)/bin/activate && \
	  colcon build --packages-select terrasim_ros && \
	  colcon test --packages-select terrasim_ros --pytest-args -m colcon && \
	  colcon test-result --verbose

clean:
	rm -rf build install log out .pytest_cache
