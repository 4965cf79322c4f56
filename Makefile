# gmctl: `make run` and `make test` set up first if needed (a .venv in the checkout).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: help install run test bench lint clean

help:  ## list the targets
	@grep -E '^[a-z]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)  ## create .venv and install gmctl with its test tools

run: $(STAMP)  ## the main job: plan, execute and dream on rivella and box in ./store, then report
	$(BIN)/python -m gmctl.run_demo

test: $(STAMP)  ## run the test suite
	$(BIN)/python -m pytest

bench: $(STAMP)  ## print the speed figures (forward kinematics, Q1, forest, dreaming, planning)
	$(BIN)/python -m bench

lint: $(STAMP)  ## byte-compile everything (cheap syntax check)
	$(BIN)/python -m compileall -q gmctl tests bench

clean:  ## remove the virtual environment and caches (the store is kept)
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
