"""Defaults of the protocols that command-line help shows, in a module that imports nothing.

``gmctl plan --help``, ``gmctl report --help`` and ``gmctl evolve --help`` show these numbers; keeping them here (the
bottom layer) lets the CLI show them without loading the modules that use them (scikit-learn,
pybullet, trimesh). Each module that uses a default binds it under its own name
(``report.evaluate.DEFAULT_GRASPS``, ``workflow.evolve.DEFAULT_GRASPS``, ``workflow.rstar.P5_GRASPS``).
"""

from __future__ import annotations

# ------------------------------------------------------------------ grasp: Ferrari-Canny Q1
#: Coulomb friction coefficient of search, validation and reports (grasp.quality.DEFAULT_MU).
GRASP_MU = 1.0
#: Edges per linearised friction cone (grasp.quality.DEFAULT_EDGES).
GRASP_EDGES = 8

# ------------------------------------------------------------------ planner: the HFTS search
#: HFTS iterations per level (the paper's value).
PLANNER_ITERATIONS = 40
#: Re-planning attempts per grasp (the reference implementation used up to 10; planner.search.DEFAULT_ATTEMPTS).
PLANNER_ATTEMPTS = 10
#: Default alpha per heuristic: alpha R should span what Q spans. R is the standardised reach of
#: gmctl.heuristic.scaling (stable across generations). Over the top-level tables of rivella and
#: box, Q1's p10-p90 span is 0.07-0.12; R's is 0.44-0.67 (forest, generation 0 and evolved) and
#: 1.3-1.8 (kd-tree); alpha = Q span / R span: forest 0.10-0.20, kd-tree 0.05-0.07
#: (docs/manifold-defaults.md). R* has no Q to balance: its alpha is unused (None).
PLANNER_ALPHA = {"forest": 0.15, "kdtree": 0.06, "rstar": None}

# ------------------------------------------------------------------ hand: C_free samples
#: Most configurations one ``hand sample`` draws: 10^7 x 7 float64 is 560 MB in memory and on disk.
MAX_SAMPLES = 10**7

# ------------------------------------------------------------------ report: evaluation by planning
#: The six objects of the paper's Fig. 7 and 9.
EVALUATION_OBJECTS = ("rivella", "box", "pen", "jug", "ball", "key")
#: Grasps per object, heuristic and generation of ``gmctl report --evaluate`` (the paper used 100).
EVALUATION_GRASPS = 10

# ------------------------------------------------------------------ evolve: the paper's protocol
#: The training objects from the start (the paper's first two).
TRAINING_OBJECTS = ("rivella", "box")
#: Grasps per object and generation: |M_E| = 40 on two objects, as the paper.
EVOLVE_GRASPS = 20
#: Grasps per object of an evaluation (the paper: 100 simulated grasps per object per generation).
EVOLVE_EVALUATE_GRASPS = 100
#: Searches per evaluated grasp: epsilon measures the heuristic on every planned grasp, valid or
#: not, so one search per grasp suffices (re-planning hard objects up to 10 times cost 2-5 s a
#: grasp at N_i = 10^5, which the budget of make paper cannot pay for 800 grasps a generation).
EVOLVE_EVALUATE_ATTEMPTS = 1
#: ``--until-stable`` without ``--generations`` stops here at the latest.
EVOLVE_MAX_GENERATIONS = 300
#: The preset of Fig. 4b: the balanced constants with a random |M_E| per generation.
RANDOM_PRESET = "balanced-random"

# ------------------------------------------------------------------ R*: the physics check (P.5)
#: The objects of the P.5 check and the trials per object (the paper: six per object, 30 in all).
P5_OBJECTS = ("rivella", "box", "pen", "jug", "ball")
P5_GRASPS = 6

__all__ = ["EVALUATION_GRASPS", "EVALUATION_OBJECTS", "EVOLVE_EVALUATE_ATTEMPTS", "EVOLVE_EVALUATE_GRASPS",
           "EVOLVE_GRASPS", "EVOLVE_MAX_GENERATIONS", "MAX_SAMPLES", "P5_GRASPS", "P5_OBJECTS", "PLANNER_ALPHA",
           "PLANNER_ATTEMPTS", "PLANNER_ITERATIONS", "RANDOM_PRESET",
           "TRAINING_OBJECTS"]
