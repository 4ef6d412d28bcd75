# Two commands set everything up on a fresh machine (see README.md):
#   make demo   the main job     make test   the test suite
# Both create .venv, install the tested versions (constraints.txt) and, when run as root,
# the Debian packages that Open3D and the diagram renderer need. A second run installs nothing.

PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEBS := libusb-1.0-0 graphviz

.PHONY: demo test test-all lint setup debs clean-venv

demo: setup
	$(PY) -m miscgrasp_drake.cli demo --out out

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q tests
	$(PY) -m pytest -q --nbmake notebooks

test-all: setup
	$(PY) -m pytest -q -m "slow or not slow" tests

lint: setup
	$(VENV)/bin/ruff check .

setup: debs $(STAMP)

debs:
	@missing=""; for p in $(DEBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else echo "warning: missing Debian packages:$$missing (run as root or install them)"; fi; \
	fi

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): pyproject.toml constraints.txt | $(PY)
	$(PY) -m pip install -q -c constraints.txt -e '.[test]'
	@touch $@

clean-venv:
	rm -rf $(VENV)
