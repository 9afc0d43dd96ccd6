# All set-up is done here: each target creates or updates the virtual environment first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# DDS stays on this host, on a domain of the project's own.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 57
export AMENT_PREFIX_PATH := $(abspath $(VENV))

.PHONY: venv demo test bench soak lint bags report clean

$(STAMP): setup.py setup.cfg requirements-ros.txt requirements-dev.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-ros.txt -r requirements-dev.txt -e .
	touch $(STAMP)

venv: $(STAMP)

DEMO := build/demo

demo: $(STAMP)
	$(VENV)/bin/eha scenario all
	$(VENV)/bin/eha ros all --record $(DEMO)/bags
	$(VENV)/bin/eha report --bags $(DEMO)/bags --out $(DEMO)/figures
	@echo "bags: $(DEMO)/bags   figures: $(DEMO)/figures"

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

bench: $(STAMP)
	$(VENV)/bin/eha bench

soak: $(STAMP)
	$(VENV)/bin/eha soak

bags: $(STAMP)
	$(VENV)/bin/eha bags

report: $(STAMP)
	$(VENV)/bin/eha report --out docs/figures

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build install log *.egg-info
