# gmctl: `make run` and `make test` set up first if needed (a .venv in the checkout).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: help install run test bench lint schemas clean paper paper-quick paper-balanced paper-presets

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	$(BIN)/python -m gmctl.planner.compile_kernels  # compile the numba kernels once (numba caches them)
	touch $(STAMP)

install: $(STAMP)  ## create .venv and install gmctl with its test tools

run: $(STAMP)  ## the main job: plan, execute and dream on rivella and box in ./store, then report
	$(BIN)/python examples/run_demo.py

# PYTHONDONTWRITEBYTECODE cleared: pytest keeps its assertion-rewritten test modules (and Python
# gmctl's modules) as bytecode in __pycache__, so the two workers, the commands the tests start
# and the next run read them instead of rewriting all 57 test modules in every process (3 s each).
# --no-loadscope-reorder: the modules go out in tests/conftest.py's order (the longest first);
# xdist's own order (most tests first) started test_paper.py last, the other worker idle meanwhile.
test: $(STAMP)  ## run the test suite (two workers, pytest-xdist; one module per worker at a time)
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder

bench: $(STAMP)  ## print the speed figures (forward kinematics, Q1, forest, dreaming, planning, the test suite)
	$(BIN)/python -m bench

lint: $(STAMP)  ## byte-compile, ruff (pyflakes, bugbear, import order) everywhere, mypy on the core
	$(BIN)/python -m compileall -q gmctl tests bench examples
	$(BIN)/ruff check gmctl tests bench examples
	$(BIN)/mypy

schemas: $(STAMP)  ## regenerate schemas/gmctl.store.v1.json from the store layout in gmctl/store/layout.py
	$(BIN)/python -m gmctl.store.layout_schema --write

clean:  ## remove the virtual environment and caches (the store is kept)
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info

# ---------------------------------------------------------------------------------------------
# The paper's protocol (Sec. IV) into its own stores, then its figures: make paper (resumable:
# run it again and it goes on where it stopped). The protocol re-plans at most 3 times
# (--attempts 3) and the evaluations search once per grasp (epsilon counts every planned grasp,
# valid or not): re-planning the hard objects (pen, jug, key, rivella_big, disk) 10 times cost
# 2-5 s a grasp on a loaded machine. Sized for 60 minutes on this 2-core machine (issue 7;
# measured times in docs/paper/README.md):
# - balanced (Fig. 4a, 6, 7, 8, 9, P.5): the paper's N_i = 10^5, 150 generations (the paper's
#   Fig. 8 runs to 126), rivella_big introduced when stable (at 100 at the latest), disk when
#   stable again (at 125 at the latest), epsilon evaluated every 20 generations and at the end
#   over 30 grasps per object on 8 objects, then R* against R (50 grasps per object) and P.5
#   (6 physics trials on each of 5 objects);
# - balanced-random, aggressive, conservative (Fig. 6): N_i = 5*10^4 until stable (160
#   generations at most), no evaluations, one after the other beside the balanced run
#   (make -j2); |S_n| is drawn scaled to 10^5 (N_r is proportional to N_i).
# On a loaded machine it takes longer; it is resumable, so stop it and run make paper again.
PAPER_STORE ?= paper-store
PAPER_OUT   ?= paper-out
PAPER_SEED  ?= 0
PAPER_MAIN  := --samples 100000 --generations 150 --grasps 20 --attempts 3 \
               --introduce rivella_big@stable:100 --introduce disk@stable:125 \
               --evaluate-every 20 --evaluate-grasps 30 --rstar --rstar-grasps 50 --p5-grasps 6
PAPER_FIG6  := --samples 50000 --until-stable --max-generations 160 --grasps 20 --attempts 3

# the four stores share one cache: each object's hierarchy and Q1 tables are computed once (README)
paper paper-balanced paper-presets: export GMCTL_CACHE ?= $(PAPER_STORE)/shared-cache
paper-quick: export GMCTL_CACHE ?= $(PAPER_QUICK_STORE)/shared-cache

paper: $(STAMP)  ## the paper's protocol into ./paper-store (under 60 min on 2 cores, resumable), figures in ./paper-out
	$(MAKE) -j2 paper-balanced paper-presets
	$(BIN)/gmctl report --paper $(PAPER_OUT) --stores $(PAPER_STORE)

paper-balanced: $(STAMP)
	mkdir -p $(PAPER_STORE)/logs
	$(BIN)/gmctl evolve --store $(PAPER_STORE)/balanced --seed $(PAPER_SEED) $(PAPER_MAIN) \
	    >> $(PAPER_STORE)/logs/balanced.ndjson

paper-presets: $(STAMP)
	mkdir -p $(PAPER_STORE)/logs
	for preset in balanced-random aggressive conservative; do \
	    $(BIN)/gmctl evolve --store $(PAPER_STORE)/$$preset --preset $$preset --seed $(PAPER_SEED) $(PAPER_FIG6) \
	        >> $(PAPER_STORE)/logs/$$preset.ndjson || exit $$?; \
	done

# The same steps in a few minutes (tiny N_i, few generations and grasps, BIC over at most 4 GMM
# components instead of 8); tests/test_paper.py runs them.
PAPER_QUICK_STORE ?= paper-quick-store
PAPER_QUICK_OUT   ?= paper-quick-out
QUICK_COMMON := --samples 2000 --trees 3 --depth 6 --m-max 4 --iterations 6 --attempts 2
QUICK_MAIN   := $(QUICK_COMMON) --generations 4 --grasps 6 --introduce rivella_big@stable:2 \
                --introduce disk@stable:3 --evaluate-every 2 --evaluate-grasps 1 --rstar --rstar-grasps 2 --rstar-min-experiences 10 --p5-grasps 1 \
                --evaluate-objects rivella,box,ball --p5-objects rivella,box
QUICK_FIG6   := $(QUICK_COMMON) --generations 2 --grasps 3
# balanced-random draws its grasps per object in 10-30 (the paper's); the quick run draws 2-6
QUICK_RANDOM := --grasps-range 2-4
# more options of the report (tests/test_paper.py passes --json and reads its record from stdout)
QUICK_REPORT ?=

paper-quick: $(STAMP)  ## the paper's protocol and figures in a few minutes (tiny sizes) in ./paper-quick-out
	$(BIN)/gmctl evolve --store $(PAPER_QUICK_STORE)/balanced $(QUICK_MAIN) > /dev/null
	for preset in balanced-random aggressive conservative; do \
	    $(BIN)/gmctl evolve --store $(PAPER_QUICK_STORE)/$$preset --preset $$preset $(QUICK_FIG6) \
	        $$([ $$preset = balanced-random ] && echo $(QUICK_RANDOM)) > /dev/null || exit $$?; \
	done
	$(BIN)/gmctl report --paper $(PAPER_QUICK_OUT) --stores $(PAPER_QUICK_STORE) $(QUICK_REPORT)
