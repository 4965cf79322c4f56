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

bench: $(STAMP)  ## print the speed figures (forward kinematics, Q1, forest, dreaming, planning)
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
# run it again and it goes on where it stopped). Measured on this 2-core machine while shared
# with other jobs: a balanced generation at N_i = 10^5 with 2 x 20 grasps took 11-17 s at load 4
# (plan and execute 3-6 s, dream 8-11 s) and 50 s at load 6 (make bench: bench_evolve, with the
# HFTS builds of a fresh store); planning one grasp on the harder objects (pen, jug, key,
# rivella_big, disk) takes 0.2-0.6 s a search at load 12, and re-planning invalid ones up to 10
# times made it 2-5 s a grasp, so the protocol re-plans at most 3 times (--attempts 3) and the
# evaluations search once per grasp (epsilon counts every planned grasp, valid or not).
# Budget, for a machine this job has to itself (about 3x faster than at load 6):
# - balanced (Fig. 4a, 7, 8, 9, P.5): N_i = 10^5, 100 generations, rivella_big and disk introduced
#   when stable (at generation 40 and 70 at the latest, so that Fig. 8 has them even if |S_n| never
#   settles), evaluated every 10 generations with 100 grasps on 8 objects (about 1 min each), then
#   R* against R (100 grasps per object) and P.5 (6 trials per object): about 35-40 min;
# - balanced-random, aggressive, conservative (Fig. 6): N_i = 2 x 10^4 (|S_n| is drawn scaled to
#   10^5, since N_r is proportional to N_i), 100 generations each, no evaluations: about 7 min each,
#   run beside the balanced one (make -j2); the 60 minutes do not allow 10^5 for them.
# On a loaded machine it takes longer; it is resumable, so stop it and run make paper again.
PAPER_STORE ?= paper-store
PAPER_OUT   ?= paper-out
PAPER_SEED  ?= 0
# Sized for 60 minutes on the 2-core machine (issue 7): the balanced evolution at the paper's
# N_i = 10^5, evaluated every 20 generations over 30 grasps per object (R* against R over 50);
# the three other presets at N_i = 5*10^4 until stable (100 generations at most), |S_n| drawn
# scaled to 10^5 (N_r is proportional to N_i).
PAPER_MAIN  := --samples 100000 --generations 130 --grasps 20 --attempts 3 \
               --introduce rivella_big@stable:80 --introduce disk@stable:105 \
               --evaluate-every 20 --evaluate-grasps 30 --rstar --rstar-grasps 50 --p5-grasps 6
PAPER_FIG6  := --samples 50000 --until-stable --max-generations 120 --grasps 20 --attempts 3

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

# The same steps in a few minutes (tiny N_i, few generations and grasps); tests/test_paper.py runs them.
PAPER_QUICK_STORE ?= paper-quick-store
PAPER_QUICK_OUT   ?= paper-quick-out
QUICK_COMMON := --samples 2000 --trees 3 --depth 6 --iterations 6 --attempts 2
QUICK_MAIN   := $(QUICK_COMMON) --generations 4 --grasps 6 --introduce rivella_big@stable:2 \
                --introduce disk@stable:3 --evaluate-every 2 --evaluate-grasps 1 --rstar --rstar-grasps 2 --rstar-min-experiences 10 --p5-grasps 1 \
                --evaluate-objects rivella,box,ball --p5-objects rivella,box
QUICK_FIG6   := $(QUICK_COMMON) --generations 2 --grasps 3
# balanced-random draws its grasps per object in 10-30 (the paper's); the quick run draws 2-6
QUICK_RANDOM := --grasps-range 2-4

paper-quick: $(STAMP)  ## the paper's protocol and figures in a few minutes (tiny sizes) in ./paper-quick-out
	$(BIN)/gmctl evolve --store $(PAPER_QUICK_STORE)/balanced $(QUICK_MAIN) > /dev/null
	for preset in balanced-random aggressive conservative; do \
	    $(BIN)/gmctl evolve --store $(PAPER_QUICK_STORE)/$$preset --preset $$preset $(QUICK_FIG6) \
	        $$([ $$preset = balanced-random ] && echo $(QUICK_RANDOM)) > /dev/null || exit $$?; \
	done
	$(BIN)/gmctl report --paper $(PAPER_QUICK_OUT) --stores $(PAPER_QUICK_STORE)
