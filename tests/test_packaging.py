"""The built wheel works on its own: installed into a fresh venv, away from the checkout.

The venv gets gmctl from the wheel only; its dependencies come from the test environment's
site-packages through a ``.pth`` line (no download, and the checkout's editable install is
not visible: ``.pth`` files of a path added that way are not processed).
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


#: Top-level folders of a checkout that are no sources (stores, environments, build output).
NOT_SOURCES = {".git", ".venv", "build", "dist", "store", "paper-store", "paper-out", "paper-quick-store",
               "paper-quick-out", ".pytest_cache", ".hypothesis"}


def _not_sources(folder, names):
    top = NOT_SOURCES if Path(folder) == ROOT else set()
    return [n for n in names if n in top or n == "__pycache__" or n.endswith(".egg-info")]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    # from a copy of the sources: a build/ folder left in the checkout by an earlier build could
    # put files into the wheel that the sources no longer have
    source = tmp_path_factory.mktemp("src") / "gmctl"
    shutil.copytree(ROOT, source, symlinks=True, ignore=_not_sources)
    # the build backend's requirements (setuptools>=68, wheel) come with the test extra: pip makes
    # no isolated build environment (2 s, from the package index)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(source)], check=True, capture_output=True, timeout=600)
    (built,) = out.glob("gmctl-*.whl")
    return built


@pytest.fixture(scope="module")
def fresh_python(wheel, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fresh")
    venv.EnvBuilder(with_pip=False).create(root / "venv")
    python = root / "venv" / "bin" / "python"
    target = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                 check=True, capture_output=True, text=True).stdout.strip())
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=600)
    (target / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    return python


def test_the_test_extra_holds_what_builds_the_wheel():
    """The wheel is built without an isolated build environment, with the test extra's packages."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11 and later

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert set(project["build-system"]["requires"]) <= set(project["project"]["optional-dependencies"]["test"])


def test_the_wheel_ships_the_json_schemas(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {Path(n).name for n in names if n.startswith("gmctl/schema_files/")}
    assert shipped == {p.name for p in (ROOT / "schemas").glob("*.json")}
    assert "gmctl/py.typed" in names and "gmctl/hand/sdh.urdf" in names
    assert "gmctl/run_demo.py" not in names  # the demo of make run is an example, not library code


def away_from_the_checkout(extra=None) -> dict:
    """This environment without what could lead Python to the checkout's gmctl or store."""
    return {**{k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GMCTL_STORE")}, **(extra or {})}


def run(python, *args, cwd, stdin=None, env=None):
    return subprocess.run([str(python), "-m", "gmctl", *map(str, args)], cwd=cwd, input=stdin,
                          env=away_from_the_checkout(env), capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_the_installed_wheel_imports_experiences_and_plans(fresh_python, tmp_path):
    """The wheel's gmctl adds an experience, dreams and plans a grasp.

    The dream compiles the forest's kernel, and numba caches it in the installed package. The plan
    then runs every kernel as Python (``NUMBA_DISABLE_JIT``): compiling all of them in the fresh
    venv would take about 15 s, and they are the same kernels ``make install`` compiles in the
    checkout's venv (whose tests run them compiled). The object's hierarchy and Q1 table come
    from a shared cache (``GMCTL_CACHE``) holding the entries the checkout's gmctl planned with:
    computing the table in Python would take 6 s, and cache files written by one install serve
    another."""
    shared = {"GMCTL_CACHE": str(tmp_path / "shared")}
    where = Path(subprocess.run([str(fresh_python), "-c", "import gmctl; print(gmctl.__file__)"], cwd=tmp_path,
                                env=away_from_the_checkout(), check=True, capture_output=True,
                                text=True).stdout.strip())
    assert ROOT not in where.parents  # the wheel's copy, not the checkout's
    added = run(fresh_python, "experience", "add", "--store", "s", "-", cwd=tmp_path, env=shared,
                stdin='{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box"}\n')
    assert added.returncode == 0, added.stderr
    assert json.loads(added.stdout)["count"] == 1
    assert run(fresh_python, "dream", "--store", "s", "--samples", "1000", "--trees", "2", "--depth", "5",
               cwd=tmp_path, env=shared).returncode == 0
    assert list((where.parent / "heuristic" / "__pycache__").glob("forest_kernel.predict-*.nbi"))
    plan = ("plan", "--object", "box", "-n", "1", "--iterations", "10", "--attempts", "2")
    shutil.copytree(tmp_path / "s", tmp_path / "checkout-store")
    # the checkout's plan takes what it can from the session's shared cache; what it used, its store
    # now holds, and that becomes the wheel's shared cache
    by_checkout = run(sys.executable, *plan, "--store", "checkout-store", cwd=tmp_path)
    assert by_checkout.returncode in (0, 1), by_checkout.stderr
    (tmp_path / "shared").mkdir(exist_ok=True)
    for entry in (tmp_path / "checkout-store" / "cache").glob("*.h5"):
        shutil.copy2(entry, tmp_path / "shared" / entry.name)
    entries = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (tmp_path / "shared").glob("*.h5")}
    assert {name.split("-")[0] for name in entries} == {"hfts", "q1table"}
    planned = run(fresh_python, *plan, "--store", "s", cwd=tmp_path, env={"NUMBA_DISABLE_JIT": "1", **shared})
    assert planned.returncode in (0, 1), planned.stderr
    (record,) = [json.loads(line) for line in planned.stdout.splitlines()]
    assert record["schema"] == "gmctl.grasp/1" and record["object"]["source"] == "builtin"
    # the grasp the compiled kernels planned, timings aside
    assert record == {**json.loads(by_checkout.stdout), "timings": record["timings"], "time_s": record["time_s"]}
    # read, not rewritten (a put replaces the file), and copied into the wheel's store
    assert {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (tmp_path / "shared").glob("*.h5")} == entries
    assert set(entries) <= {p.name for p in (tmp_path / "s" / "cache").glob("*.h5")}


def test_plain_pytest_collects_the_suite(tmp_path):
    """``pytest`` run from anywhere (no checkout on sys.path, unlike ``python -m pytest`` there)."""
    result = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                             str(ROOT / "tests")], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "error" not in result.stdout.lower().split("\n")[-2]
