"""The layers of gmctl: no import runs upward or sideways, no function-level import outside the CLI.

Every module under ``gmctl/`` is parsed with ``ast`` (nothing is imported), and every
``import x`` / ``from x import y`` / relative import is checked, wherever it stands: at module
level, inside a function or a class, under ``try`` or ``if``; so is every module deferred with
``LazyModule("gmctl.x")`` (:mod:`gmctl.lazy`), which imports it at its first use. A top-level unit of ``gmctl``
(a package such as ``gmctl.sim`` or a module such as ``gmctl.errors``) may import only units
of a lower layer; units of one layer are independent of each other. The diagram and the
reason for each layer are in ``docs/ARCHITECTURE.md``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "gmctl"

#: Bottom to top. A unit imports only units of a lower layer.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("__init__",),                             # the package root: __version__
    ("errors", "tolerances", "defaults", "compiled", "lazy"),   # exit codes; scales; --help's defaults; numba; lazy libraries
    ("schemas", "files", "rotations"),         # record schemas, atomic output files; SO(3), poses
    ("hand", "objects", "store"),              # the SDH; the objects; the HDF5 memory (arrays only)
    ("grasp",),                                # grasp code, Q1, rigid fits and poses
    ("records",),                              # parse, validate, write records; experiences into batches
    ("heuristic", "sim"),                      # R, R*, kd-tree; pybullet scenes, execution, physics
    ("planner",),                              # HFTS search, realising grasps (checks in sim scenes)
    ("manifold",),                             # GMM, Alg. 1/2, dreaming; a store's heuristics
    ("report",),                               # metrics, evaluations, verdicts, plots, the paper
    ("workflow",),                             # protocols: plan many objects, evolve, R* evaluation
    ("cli",),                                  # click commands (lazy imports allowed)
    ("__main__", "run_demo"),                  # entry points
)
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}
#: Where function-level imports are allowed (start-up speed of ``gmctl --help``).
LAZY_ALLOWED = ("cli",)


@dataclass(frozen=True)
class Import:
    """One import statement's target inside gmctl."""

    path: Path
    line: int
    source: str            # importing module, dotted
    target: str            # imported module, or package.name for ``from package import name``, dotted
    statement: str         # as written, relative imports resolved: ``from gmctl.sim import scene``
    in_function: bool
    type_checking: bool


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def units_on_disk() -> set[str]:
    """The top-level units of the package: its modules and subpackages (``__init__`` is the root)."""
    return {path.relative_to(PACKAGE).parts[0].removesuffix(".py") for path in PACKAGE.rglob("*.py")}


def unit_of(module: str, units: set[str] | None = None) -> str:
    """Top-level unit of a dotted gmctl name: ``gmctl.sim.scene`` -> ``sim``; the root and names
    defined in it (``gmctl``, ``gmctl.__version__``) -> ``__init__``. ``units``: those on disk
    (``units_on_disk()``, listed once by a caller that asks for many names)."""
    parts = module.split(".")
    if units is None:
        units = units_on_disk()
    return parts[1] if len(parts) > 1 and parts[1] in units else "__init__"


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _is_lazy_module(node: ast.AST) -> bool:
    """``LazyModule("dotted.name")``: an import deferred to the module's first use."""
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "LazyModule"
            and len(node.args) == 1 and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str))


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[tuple[str, str]]:
    """``(target, statement)`` per imported name."""
    if isinstance(node, ast.Import):
        return [(alias.name, f"import {alias.name}") for alias in node.names]
    base = node.module or ""
    if node.level:
        package = module.split(".") if is_package else module.split(".")[:-1]
        package = package[:len(package) - (node.level - 1)]
        base = ".".join(package + ([node.module] if node.module else []))
    # from package import x: x may be a module (from gmctl import sim) or a name of the package
    return [(f"{base}.{alias.name}" if alias.name != "*" else base, f"from {base} import {alias.name}")
            for alias in node.names]


def imports_of(path: Path) -> list[Import]:
    """Every import statement of one file, with where it stands."""
    module = module_name(path)
    found = []

    def visit(node, in_function, type_checking):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                for target, statement in _targets(child, module, path.name == "__init__.py"):
                    found.append(Import(path, child.lineno, module, target, statement, in_function, type_checking))
            elif _is_lazy_module(child):
                target = child.args[0].value  # type: ignore[attr-defined]
                found.append(Import(path, child.lineno, module, target, f"LazyModule({target!r})", in_function,
                                    type_checking))
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                visit(child, True, type_checking)
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.body:
                    visit(ast.Module(body=[stmt], type_ignores=[]), in_function, True)
                for stmt in child.orelse:
                    visit(ast.Module(body=[stmt], type_ignores=[]), in_function, type_checking)
            else:
                visit(child, in_function, type_checking)

    visit(ast.parse(path.read_text(), filename=str(path)), False, False)
    return found


def all_imports() -> list[Import]:
    return [imp for path in sorted(PACKAGE.rglob("*.py")) for imp in imports_of(path)]


def upward_imports(imports: list[Import]) -> list[str]:
    """One line per import that runs upward or sideways (``file:line: a (layer i) imports b (layer j)``)."""
    problems, units = [], units_on_disk()
    for imp in imports:
        if not (imp.target == "gmctl" or imp.target.startswith("gmctl.")):
            continue
        source, target = unit_of(imp.source, units), unit_of(imp.target, units)
        where = f"{imp.path.relative_to(PACKAGE.parent)}:{imp.line}"
        for unit in (source, target):
            if unit not in RANK:
                problems.append(f"{where}: gmctl.{unit} is in no layer; add it to LAYERS in tests/test_layers.py "
                                "and to the diagram of docs/ARCHITECTURE.md")
        if source == target or source not in RANK or target not in RANK:
            continue
        if RANK[target] >= RANK[source]:
            kind = "sideways (same layer)" if RANK[target] == RANK[source] else "upward"
            problems.append(f"{where}: {imp.source} (layer {RANK[source]}: {source}) runs {kind} to layer "
                            f"{RANK[target]} ({target}): {imp.statement}")
    return problems


def function_level_imports(imports: list[Import]) -> list[str]:
    units = units_on_disk()
    return [f"{imp.path.relative_to(PACKAGE.parent)}:{imp.line}: {imp.statement} inside a function"
            for imp in imports
            if imp.in_function and not imp.type_checking and unit_of(imp.source, units) not in LAZY_ALLOWED]


def module_graph(imports: list[Import]) -> nx.DiGraph:
    """Module -> imported gmctl module (``from package import name`` counts as the package, or the
    submodule ``name`` when that is a module), TYPE_CHECKING imports left out."""
    modules = {module_name(path) for path in PACKAGE.rglob("*.py")}
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for imp in imports:
        if imp.type_checking:
            continue
        target = imp.target
        while target and target not in modules:
            target = target.rpartition(".")[0]
        if target and target != imp.source:
            graph.add_edge(imp.source, target)
    return graph


@pytest.fixture(scope="module")
def package_imports() -> list[Import]:
    """The imports of gmctl's modules, parsed once for the three checks below (0.3 s a parse)."""
    return all_imports()


def test_no_import_runs_upward_or_sideways(package_imports):
    problems = upward_imports(package_imports)
    assert not problems, "imports against the layers:\n" + "\n".join(problems)


def test_no_function_level_import_outside_the_cli(package_imports):
    problems = function_level_imports(package_imports)
    assert not problems, "function-level imports (only gmctl/cli/ may import lazily):\n" + "\n".join(problems)


def test_modules_import_each_other_without_cycles(package_imports):
    cycles = list(nx.simple_cycles(module_graph(package_imports)))
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(cycle + cycle[:1]) for cycle in cycles)


def test_every_unit_of_gmctl_is_in_a_layer():
    on_disk = units_on_disk()
    units = {unit_of(module_name(path), on_disk) for path in PACKAGE.rglob("*.py")}
    assert units - set(RANK) == set()


# ----------------------------------------------------------------- the checker itself
def _scan(tmp_path, monkeypatch, files: dict[str, str]) -> list[Import]:
    for name, text in files.items():
        path = tmp_path / "gmctl" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    monkeypatch.setitem(globals(), "PACKAGE", tmp_path / "gmctl")
    return all_imports()


def test_checker_finds_upward_sideways_and_relative_imports(tmp_path, monkeypatch):
    imports = _scan(tmp_path, monkeypatch, {
        "__init__.py": "",
        "hand/__init__.py": "",
        "objects/__init__.py": "",
        "manifold/__init__.py": "",
        "hand/model.py": "import numpy\n\n\ndef f():\n    from gmctl.manifold import dream\n",
        "hand/kinematics.py": "from ..objects import load\nfrom . import model\n",
        "grasp/code.py": "import gmctl.hand.model as model\nfrom gmctl import errors\n",
        "errors.py": "from gmctl import __version__\n",
        "tolerances.py": "from gmctl import grasp\n",
    })
    problems = upward_imports(imports)
    assert problems == [
        "gmctl/hand/kinematics.py:1: gmctl.hand.kinematics (layer 3: hand) runs sideways (same layer) to layer 3 "
        "(objects): from gmctl.objects import load",
        "gmctl/hand/model.py:5: gmctl.hand.model (layer 3: hand) runs upward to layer 8 (manifold): "
        "from gmctl.manifold import dream",
        "gmctl/tolerances.py:1: gmctl.tolerances (layer 1: tolerances) runs upward to layer 4 (grasp): "
        "from gmctl import grasp",
    ]
    lazy = function_level_imports(imports)
    assert lazy == ["gmctl/hand/model.py:5: from gmctl.manifold import dream inside a function"]


def test_checker_follows_lazy_modules(tmp_path, monkeypatch):
    imports = _scan(tmp_path, monkeypatch, {
        "__init__.py": "",
        "report/plots.py": "",
        "planner/plan.py": "",
        "workflow/report.py": "from gmctl.lazy import LazyModule\n_plots = LazyModule(\"gmctl.report.plots\")\n",
        "sim/scene.py": "from gmctl.lazy import LazyModule\n_plan = LazyModule(\"gmctl.planner.plan\")\n",
    })
    assert upward_imports(imports) == [
        "gmctl/sim/scene.py:2: gmctl.sim.scene (layer 6: sim) runs upward to layer 7 (planner): "
        "LazyModule('gmctl.planner.plan')",
    ]
    assert ("gmctl.workflow.report", "gmctl.report.plots") in module_graph(imports).edges


def test_checker_allows_type_checking_and_cli_lazy_imports(tmp_path, monkeypatch):
    imports = _scan(tmp_path, monkeypatch, {
        "__init__.py": "",
        "sim/execute.py": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from gmctl.sim.physics import R\n"
                           "def f():\n    if TYPE_CHECKING:\n        from gmctl.sim.physics import R\n"),
        "sim/physics.py": "from gmctl.sim.execute import f\n",
        "cli/main.py": "def main():\n    from gmctl.cli import plan\n    import json\n",
        "cli/plan.py": "from gmctl.workflow.evolve import Evolution\n",
    })
    assert upward_imports(imports) == []
    assert function_level_imports(imports) == []
    assert list(nx.simple_cycles(module_graph(imports))) == []


def test_checker_finds_a_cycle_and_a_unit_in_no_layer(tmp_path, monkeypatch):
    imports = _scan(tmp_path, monkeypatch, {
        "__init__.py": "",
        "sim/execute.py": "from gmctl.sim.physics import physics_check\n",
        "sim/physics.py": "def f():\n    from gmctl.sim.execute import check_pose\n",
        "newthing.py": "from gmctl import errors\n",
    })
    cycles = list(nx.simple_cycles(module_graph(imports)))
    assert [sorted(c) for c in cycles] == [["gmctl.sim.execute", "gmctl.sim.physics"]]
    assert any("gmctl.newthing is in no layer" in p for p in upward_imports(imports))


def test_each_unit_stands_in_one_layer():
    units = [unit for layer in LAYERS for unit in layer]
    assert len(units) == len(set(units))


def run_probe(source: str, *args: str) -> dict:
    """The JSON line a fresh interpreter running ``source`` (with ``args``) prints."""
    import json
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", source, *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


#: A fresh process imports the planner and the dream, then builds a hierarchy (of a small cloud),
#: noting the thread pools its k-means runs under.
FIRST_HIERARCHY = """
import json, sys
import numpy as np
import threadpoolctl
import gmctl.workflow.plan_many, gmctl.planner.plan, gmctl.manifold.dream
from gmctl.planner import hfts
before = "sklearn" in sys.modules
joblib = "joblib" in sys.modules
pools, split = [], hfts._split
def spy(*args):
    if not pools:  # the first split: the limit is entered once for the whole build
        pools.extend(threadpoolctl.threadpool_info())
    return split(*args)
hfts._split = spy
points = np.random.default_rng(0).normal(size=(300, 3))
hfts.build_hierarchy_from_points(points, points / np.linalg.norm(points, axis=1)[:, None])
print(json.dumps({"before": before, "joblib": joblib, "after": "sklearn.cluster" in sys.modules, "pools": pools}))
"""


def test_planning_imports_scikit_learn_only_when_it_builds_a_hierarchy():
    """``gmctl.lazy``: a plan on a store with its hierarchy cached loads no scikit-learn (0.7-1 s).

    The first hierarchy of a process then imports it, before entering ``threadpool_limits(1)``:
    threadpoolctl limits only the libraries already loaded, and scikit-learn's OpenMP runtime loaded
    inside ran k-means on every core (box on a busy 2-core machine: 3.1 s of CPU instead of 1.3 s).
    """
    seen = run_probe(FIRST_HIERARCHY)
    assert (seen["before"], seen["after"]) == (False, True)
    assert seen["joblib"] is False  # the forest grows trees in parallel only when asked (0.09 s)
    assert any(pool["user_api"] == "openmp" for pool in seen["pools"])  # scikit-learn's, loaded before the limit
    assert {pool["num_threads"] for pool in seen["pools"]} == {1}


FIRST_MIXTURE = """
import json, sys
import numpy as np
import threadpoolctl
from gmctl.manifold import gmm
before = "sklearn" in sys.modules
pools, limits, em, limit = [], [], gmm._em, gmm.threadpool_limits
def spy(*args):
    if not pools:
        pools.extend(threadpoolctl.threadpool_info())
    return em(*args)
def counted(*args, **kwargs):
    limits.append(1)
    return limit(*args, **kwargs)
gmm._em, gmm.threadpool_limits = spy, counted
X = np.random.default_rng(0).normal(size=(400, 3))
gmm.fit_gmm_bic(X, m_max=3, seed=0, max_fit_samples=None)
print(json.dumps({"before": before, "pools": pools, "limits": len(limits)}))
"""


def test_a_bic_fit_limits_every_thread_pool_once():
    """EM runs on one thread (its arrays are small): the limit is entered once per BIC fit, not once
    per m (each ``threadpool_limits`` scans the loaded libraries, 3 ms; 2 s of the test suite), and
    after scikit-learn is imported, so that its OpenMP runtime is limited too."""
    seen = run_probe(FIRST_MIXTURE)
    assert seen["before"] is False and seen["limits"] == 1
    assert any(pool["user_api"] == "openmp" for pool in seen["pools"])
    assert {pool["num_threads"] for pool in seen["pools"]} == {1}


REPORT_PROBE = """
import json, sys
from gmctl.workflow.report import report
HEAVY = ("matplotlib", "trimesh", "numba", "pybullet", "sklearn")
found = report(sys.argv[1])
seen = [name for name in HEAVY if name in sys.modules]
import gmctl.report.evaluate, gmctl.report.plots
print(json.dumps({"rows": found.rows, "seen": seen, "control": [name for name in HEAVY if name in sys.modules]}))
"""


def test_a_report_of_the_generations_loads_no_planner_mesh_or_plotting_library(tmp_path):
    """``gmctl report`` without --evaluate or --plot imports neither the planner (numba, pybullet)
    nor the meshes (trimesh) nor matplotlib: 0.95 s instead of 2.2 s."""
    (tmp_path / "store").mkdir()
    seen = run_probe(REPORT_PROBE, str(tmp_path / "store"))
    assert seen["rows"] == [] and seen["seen"] == []
    assert {"matplotlib", "trimesh", "numba", "pybullet"} <= set(seen["control"])  # the probe can see them


def test_a_lazy_module_imports_at_its_first_attribute():
    from gmctl.lazy import LazyModule

    lazy = LazyModule("json")
    assert "not imported yet" in repr(lazy)
    assert lazy.dumps([1]) == "[1]"
    assert "imported" in repr(lazy) and "not" not in repr(lazy)


def test_lint_checks_every_module_of_the_package():
    """``make lint``'s ruff checks every module of gmctl (an exclude written "store" once skipped
    the whole of gmctl/store as well as the store folder at the root)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--show-files", "gmctl"], cwd=PACKAGE.parent,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    listed = {Path(line.strip()).resolve() for line in done.stdout.splitlines() if line.strip().endswith(".py")}
    modules = {path.resolve() for path in PACKAGE.rglob("*.py")}
    assert PACKAGE / "store" / "h5io.py" in modules
    assert modules - listed == set()
