# sb3-aacher: set-up, demo, tests and lint. Every target builds .venv from the project's own files.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
EXTRAS ?= dev,limo,dist,zoo,bench
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup demo test test-all lint types format clean

setup: $(STAMP)

# System libraries: OSMesa for headless MuJoCo rendering, libusb for open3d (skipped when not root or not Debian).
$(STAMP): pyproject.toml constraints.txt
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		dpkg -s libosmesa6 libusb-1.0-0 >/dev/null 2>&1 || \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 libusb-1.0-0 >/dev/null); \
		dpkg -s ros-core python3-rospy python3-sensor-msgs python3-trajectory-msgs python3-std-msgs >/dev/null 2>&1 || \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ros-core python3-rospy python3-sensor-msgs python3-trajectory-msgs python3-std-msgs >/dev/null) || \
		echo "ROS 1 (Debian's ros-core, python3-rospy) is not installable here: the ROS tests will skip"; \
	fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/aacher-demo --out runs/demo

# Lint and types first (seconds), then the tests: CI runs exactly this.
test: lint types
	$(BIN)/python -m pytest -q

# The slow learning checks that stay out of the default run.
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ""

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# mypy over the four packages; pyproject's exclude list names the files not yet clean, and only shrinks.
types: $(STAMP)
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
