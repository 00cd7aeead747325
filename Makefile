# uav-geoloc: one entry point for set-up, run, test and benchmarks.
# `make run` and `make test` are all a new machine needs (Python 3.11 with pip and venv).

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

PYTHON ?= python3
VENV   := $(CURDIR)/.venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.stamp

PKGS       := uav_msgs_py uav_tracker uav_planner uav_geoloc_sim bringup
PKG_FILES  := $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)
# tf2_msgs (TFMessage only): an ament_cmake interface package built into the venv (no wheel exists)
TF2_MSGS   := src/tf2_msgs/package.xml src/tf2_msgs/CMakeLists.txt src/tf2_msgs/msg/TFMessage.msg
TF2_BUILD  := $(VENV)/build/tf2_msgs
LINT_PATHS := $(wildcard src bench test examples)

# --- environment of every recipe (see README.md, "Set-up notes") ---
# Fast DDS, the one RMW the wheels ship.
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
# The ROS wheels install an ament index into the venv prefix (share/ament_index);
# ament_index_python (get_package_share_directory, ...) needs AMENT_PREFIX_PATH to find it.
export AMENT_PREFIX_PATH := $(VENV)
# LD_LIBRARY_PATH needs no setting: the wheels' ros_wheels_bootstrapper.pth re-executes the
# venv's python once at start-up with LD_LIBRARY_PATH set to the wheels' libraries.
# Results and logs stay inside the tree (out/ is git-ignored).
export ROS_LOG_DIR := $(CURDIR)/out/ros_log
export MPLBACKEND := Agg

.PHONY: help venv run test lint bench colcon clean distclean

help:
	@echo "make venv       create .venv and install requirements.txt + the five src packages (editable)"
	@echo "make run        the node graph: one paper-scenario run (seed 1, 100 s, Method 2)"
	@echo "make test       pytest suites + ruff + mypy"
	@echo "make lint       ruff + mypy"
	@echo "make bench      benchmarks -> out/bench.json"
	@echo "make colcon     colcon build + colcon test of src/ (build/, install/, log/), then test-result"
	@echo "make clean      remove build products and caches (keeps .venv); distclean also .venv"

venv: $(STAMP)

# Re-installs only when requirements.txt or a package's metadata changes. The src
# packages are editable installs built with the venv's pinned setuptools and wheel
# (--no-build-isolation): nothing unpinned is fetched, and it takes seconds.
$(STAMP): requirements.txt $(PKG_FILES) $(TF2_MSGS)
	@test -x $(PY) || { echo "creating $(VENV) with $$($(PYTHON) --version)"; $(PYTHON) -m venv $(VENV); }
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --use-pep517 \
		$(foreach p,$(PKGS),-e src/$(p))
	@echo "building tf2_msgs into $(VENV) (cmake + gcc, the venv's ament_cmake and rosidl wheels; log: $(TF2_BUILD).log)"
	@rm -rf $(TF2_BUILD) && mkdir -p $(TF2_BUILD)
	@{ cmake -S src/tf2_msgs -B $(TF2_BUILD) -DCMAKE_INSTALL_PREFIX=$(VENV) -DCMAKE_PREFIX_PATH=$(VENV) \
		-DPython3_EXECUTABLE=$(PY) -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
	  && cmake --build $(TF2_BUILD) -j 2 && cmake --install $(TF2_BUILD); } > $(TF2_BUILD).log 2>&1 \
	  || { tail -40 $(TF2_BUILD).log; exit 1; }
	$(PY) -c "import tf2_msgs.msg; tf2_msgs.msg.TFMessage()"
	@touch $(VENV)/COLCON_IGNORE
	@touch $@

run: venv
	$(PY) -m bringup.run_all --scenario paper --seed 1 --planner method2 --duration 100

test: venv
	$(PY) -m pytest -q test
	$(PY) -m ruff check $(LINT_PATHS)
	$(PY) -m mypy $(foreach p,$(PKGS),-p $(p)) $(foreach d,$(wildcard bench),-p $(d))

lint: venv
	$(PY) -m ruff check $(LINT_PATHS)
	$(PY) -m mypy $(foreach p,$(PKGS),-p $(p)) $(foreach d,$(wildcard bench),-p $(d))

bench: venv
	@mkdir -p out
	$(PY) -m bench --json out/bench.json

# Builds the same packages as a ROS 2 workspace would and runs the test suite package by
# package (colcon.meta hands each package's pytest its root test/ files; test/test_colcon.py
# keeps that list complete), then reports (test-result exits non-zero on any failure).
# Uses the venv's colcon and the venv's ROS wheels.
colcon: venv
	$(VENV)/bin/colcon build --base-paths src
	$(VENV)/bin/colcon test --base-paths src --executor sequential
	$(VENV)/bin/colcon test-result --verbose

clean:
	rm -rf build install log out .pytest_cache .ruff_cache .mypy_cache
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} + 2>/dev/null || true
	find src -maxdepth 2 -name '*.egg-info' -type d -prune -exec rm -rf {} + 2>/dev/null || true

distclean: clean
	rm -rf $(VENV)
