# Two entry points for a fresh machine (root, nothing installed):
#   make run   - install everything, then run the main job: the built-in SLAM demo (nfslam run, no dataset)
#   make test  - install everything, then run the test suite
VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin
STAMP := $(VENV)/.nfslam-installed

.PHONY: install run test lint clean

install: $(STAMP)

# Open3D needs libusb at import time; torch is pinned in pyproject.toml to the CPU build on this disk.
$(STAMP): pyproject.toml
	@dpkg -s libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev]'
	@touch $@

run: install
	$(BIN)/nfslam run

test: install
	$(BIN)/pytest -q

lint: install
	$(BIN)/ruff check src tests eval
	$(BIN)/ruff format --check src tests eval

clean:
	rm -rf $(VENV) .cache .pytest_cache
