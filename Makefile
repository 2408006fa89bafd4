# cdsm_ros: `make run` and `make test` each set themselves up first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cdsm-setup
SETUP_INPUTS := requirements.txt setup.py setup.cfg package.xml tools/setup_venv.sh \
	tools/install_ros_layout.py tools/build_tf2_msgs.sh $(wildcard tools/tf2_msgs/*.* \
	tools/tf2_msgs/msg/*.msg) $(wildcard config/*.yaml config/*.dbc config/trials/*.yaml \
	launch/*.py)
# The venv holds the ROS 2 ament index (AMENT_PREFIX_PATH) and our executables.
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

# Type-checked in `make lint` (setup.cfg [mypy]): the libraries, which do not import rclpy.
MYPY_PATHS := cdsm_ros/kinematics cdsm_ros/actuation cdsm_ros/trials cdsm_ros/report \
	cdsm_ros/recording cdsm_ros/params cdsm_ros/calibration $(wildcard cdsm_ros/*.py)

.PHONY: setup run test lint pytest colcon-check bench soak clean help
help:
	@echo 'make run    set up, then run the suite on the simulated CAN bus (paper Table 1)'
	@echo 'make test   set up, then run linters and the test suite'
	@echo 'make lint | pytest | colcon-check | bench | soak | clean'

setup: $(STAMP)
$(STAMP): $(SETUP_INPUTS)
	VENV=$(VENV) tools/setup_venv.sh
	@touch $@

run: setup
	$(VENV)/bin/cdsm run --params config/cdsm.yaml

test: lint pytest colcon-check

lint: setup
	$(PY) -m flake8 cdsm_ros test bench tools launch setup.py
	$(PY) -m pydocstyle cdsm_ros test bench tools launch setup.py
	$(VENV)/bin/lint-imports --no-cache --no-logo   # setup.cfg [importlinter]: the layers
	$(PY) -m mypy $(MYPY_PATHS)
	@if command -v xmllint >/dev/null; then xmllint --noout package.xml \
		&& echo 'xmllint: package.xml well-formed'; \
		else echo 'xmllint not installed: skipped (apt-get install libxml2-utils)'; fi

pytest: setup
	$(PY) -m pytest -q

colcon-check: setup
	$(PY) tools/colcon_check.py

bench: setup
	$(PY) -m bench --output bench.json

# Faults at random while a trial loops (SOAK_DURATION seconds, default 10 min); not in `test`.
SOAK_DURATION ?= 600
soak: setup
	$(PY) -m bench.soak --duration $(SOAK_DURATION) --output soak.json

clean:
	rm -rf $(VENV) build install log .pytest_cache .hypothesis *.egg-info
