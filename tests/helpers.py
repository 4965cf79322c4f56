"""Helpers the tests share: run the real CLI entry point in-process, check one-line errors.

Imported as ``from helpers import ...`` (pytest puts ``tests/`` on the path), so the suite
runs with plain ``pytest`` as well as ``python -m pytest``.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pytest
from click.testing import CliRunner


@dataclass
class CliResult:
    exit_code: int
    stdout: str
    stderr: str

    def json(self) -> Any:
        return json.loads(self.stdout)

    def ndjson(self) -> list:
        return [json.loads(line) for line in self.stdout.splitlines() if line.strip()]


def run_cli(args: Sequence[object], input: str | bytes | None = None,
            env: Mapping[str, str | None] | None = None) -> CliResult:
    """Run ``gmctl ARGS`` through ``gmctl.cli.main.main`` (the console script's path),
    so the exit codes and one-line errors are those a user sees."""
    from gmctl.cli.main import main

    runner = CliRunner()
    with runner.isolation(input=input, env=env) as streams:
        out, err = streams[0], streams[1]
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        stdout = out.getvalue().decode()
        stderr = err.getvalue().decode() if err is not None else ""
    return CliResult(code, stdout, stderr)


def assert_clean_error(result: CliResult, exit_code: int, *needles: str) -> None:
    """A failed command: the exit code, one line on stderr, no traceback, the words."""
    assert result.exit_code == exit_code, (result.exit_code, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) >= 1
    error_lines = [line for line in lines if line.startswith("gmctl: error")]
    assert len(error_lines) == 1, result.stderr
    for needle in needles:
        assert needle.lower() in result.stderr.lower(), (needle, result.stderr)


def default_hierarchy(obj: Any, store: Any) -> Any:
    """``obj``'s HFTS with the default parameters through ``store``'s cache (the session's
    ``hierarchy_store`` fixture): read when a worker or a command built it first, else built."""
    from gmctl.planner.hfts import load_or_build_hierarchy

    return load_or_build_hierarchy(obj, cache=store)[0]


def copy_small_store(template: Path, path: Path) -> Path:
    """A fresh copy of the bootstrapped template at ``path`` (what ``gmctl dream`` would write)."""
    shutil.copytree(template, path)
    return path


def session_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The temporary folder of this session that every pytest-xdist worker sees (under ``pytest
    -n N`` the workers' folders have it as their parent; without xdist, this process's own)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if "PYTEST_XDIST_WORKER" in os.environ else base


@contextlib.contextmanager
def shared_folder(tmp_path_factory: pytest.TempPathFactory, name: str) -> Iterator[Path]:
    """A folder that every pytest-xdist worker of this session sees, held under a lock.

    Under ``pytest -n N`` the workers' temporary folders have one parent per session; the lock
    makes the first worker build what the folder holds while the others wait, then read it.
    Without xdist the folder is this process's own.
    """
    base = session_folder(tmp_path_factory)
    folder = base / f"shared-{name}"
    folder.mkdir(exist_ok=True)
    with open(base / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield folder
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def assert_integer_generation_ticks(ax: Any) -> None:
    """Every generation tick in view is a whole number (two generations once gave 0.0, 0.2 ... 1.0)."""
    low, high = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if low <= t <= high]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks
    points = {float(x) for line in ax.get_lines() for x in line.get_xdata()}
    assert all(low < x < high for x in points), (points, low, high)  # no point on or beyond the edge


def random_placements(count: int, spread: float, rng: np.random.Generator) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``count`` random placements of the hand around an object's origin, as the contact tests use.

    Placement k: the rotation ``Rotation.random(random_state=k)``, a translation of standard
    deviation ``spread`` (m) drawn from ``rng``, then joints drawn uniformly within the limits.

    Yields
    ------
    joints : np.ndarray, shape (7,)
    pose : np.ndarray, shape (4, 4)
        The palm frame in the object frame.
    """
    from scipy.spatial.transform import Rotation

    from gmctl.hand.model import LOWER, UPPER

    for k in range(count):
        pose = np.eye(4)
        pose[:3, :3] = Rotation.random(random_state=k).as_matrix()
        pose[:3, 3] = rng.normal(0.0, spread, 3)
        yield rng.uniform(LOWER, UPPER), pose
