"""Each benchmark figure beside the same figure of a baseline checkout, and their ratio.

``python -m bench --baseline /work/wt-base [--repeat K] [NAME ...]`` runs ``python -m bench NAME``
(this interpreter) alternately from the baseline's folder and from this checkout, ``K`` times
each, so both see the same machine load, and prints per figure the median of each side and
new / baseline. Run from the baseline's folder, ``import gmctl`` finds the baseline's code
(the current directory comes first on ``sys.path``). Figures are matched by name; one present on
one side only is printed without a ratio.

``--same-bench`` runs this checkout's benchmark modules on both sides: the baseline's side from a
temporary folder whose ``bench`` is this checkout's and everything else (``gmctl`` first) the
baseline's, so a figure whose protocol changed since the baseline (more seeds, say) is measured
the same way on both. The modules must then work with the baseline's gmctl.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

# "   <name padded to 56>  <value %12.4g> <unit>[   (target ...)]", as bench.util.figure prints it
_FIGURE = re.compile(r"^   (?P<name>\s*\S.*?)\s+(?P<value>[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|nan|inf))"
                     r" (?P<unit>\S*)(?:\s+\(target .*\))?$")


def parse_figures(text: str) -> list[tuple[str, str, float, str]]:
    """The figures printed by ``python -m bench``: (module, name, value, unit) in print order."""
    figures, module = [], ""
    for line in text.splitlines():
        if line.startswith("== "):
            module = line[3:].strip()
            continue
        match = _FIGURE.match(line.rstrip("\n"))
        if match:
            figures.append((module, match["name"], float(match["value"]), match["unit"]))
    return figures


def _run(folder: Path, names: list[str]) -> str:
    """stdout of ``python -m bench NAMES`` run from ``folder`` (progress goes to our stderr)."""
    done = subprocess.run([sys.executable, "-m", "bench", *names], cwd=folder, stdout=subprocess.PIPE,
                          text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"bench: error: `python -m bench {' '.join(names)}` failed in {folder} "
                         f"(exit {done.returncode}); run it there to see why")
    return done.stdout


def _mixed_folder(baseline: Path, here: Path, into: Path) -> Path:
    """A folder ``into`` of links: ``bench`` to this checkout's, every other entry to the baseline's."""
    for entry in baseline.iterdir():
        if entry.name not in ("bench", ".git", ".venv"):
            (into / entry.name).symlink_to(entry)
    (into / "bench").symlink_to(here / "bench")
    return into


def compare(baseline: Path, names: list[str], repeat: int = 1, same_bench: bool = False) -> None:
    """Run baseline and this checkout alternately ``repeat`` times; print medians and ratios.

    With ``same_bench``, the baseline's side runs this checkout's benchmark modules (module docstring).
    """
    here = Path(__file__).resolve().parent.parent
    baseline = Path(baseline).resolve()
    if not (baseline / "bench" / "__main__.py").is_file() or not (baseline / "gmctl").is_dir():
        raise SystemExit(f"bench: error: {baseline} is not a gmctl checkout with a bench/ folder; "
                         "give the baseline's top folder")
    with tempfile.TemporaryDirectory(prefix="bench-base-") as scratch:
        base_folder = _mixed_folder(baseline, here, Path(scratch)) if same_bench else baseline
        _compare(base_folder, here, names, repeat)


def _compare(baseline: Path, here: Path, names: list[str], repeat: int) -> None:
    values: dict[str, defaultdict] = {"base": defaultdict(list), "new": defaultdict(list)}
    order, units = [], {}
    for turn in range(int(repeat)):
        for side, folder in (("base", baseline), ("new", here)):
            print(f"-- run {turn + 1}/{repeat}: {side} ({folder})", file=sys.stderr, flush=True)
            for module, name, value, unit in parse_figures(_run(folder, names)):
                key = (module, name)
                if key not in units:
                    order.append(key)
                    units[key] = unit
                values[side][key].append(value)
    print(f"   {'figure (median of ' + str(repeat) + ' runs)':<60s} {'baseline':>11s} {'new':>11s} "
          f"{'new/base':>9s}")
    module_seen = None
    for key in order:
        module, name = key
        if module != module_seen:
            print(f"== {module}")
            module_seen = module
        base = np.median(values["base"][key]) if values["base"][key] else None
        new = np.median(values["new"][key]) if values["new"][key] else None
        cells = [f"{v:>11.4g}" if v is not None else f"{'-':>11s}" for v in (base, new)]
        ratio = f"{new / base:>9.3g}" if base and new is not None and base != 0 else f"{'-':>9s}"
        print(f"   {name:<60s} {cells[0]} {cells[1]} {ratio} {units[key]}", flush=True)
