"""Run every benchmark module (``bench_*.py``) in name order; ``python -m bench NAME`` runs one.

``python -m bench --baseline DIR [--repeat K] [NAME ...]`` runs the same benchmarks alternately
in the baseline checkout DIR and here and prints each figure beside its ratio to the baseline
(:mod:`bench.compare`); with ``--same-bench`` both sides run this checkout's benchmark modules.
"""

import argparse
import importlib
import pkgutil
import sys
import time
from typing import Any

import bench


def selected(modules: list[str], wanted: list[str]) -> list[str]:
    """The modules to run: those whose name contains one of ``wanted`` (all when it is empty); a
    full module name selects that module alone (``bench_plan``, not ``bench_plan_many`` too)."""
    if not wanted:
        return list(modules)
    return [m for m in modules if m in wanted or any(w in m for w in wanted if w not in modules)]


def main(argv: Any) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*",
                        help="run only the benchmarks whose name contains one of these (a full module name: that one alone)")
    parser.add_argument("--baseline", metavar="DIR", help="a baseline checkout to compare with (e.g. /work/wt-base)")
    parser.add_argument("--repeat", type=int, default=1, metavar="K",
                        help="with --baseline: runs per side, alternating; medians are printed")
    parser.add_argument("--same-bench", action="store_true",
                        help="with --baseline: run this checkout's benchmark modules on the baseline's gmctl too")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.baseline:
        from bench.compare import compare

        compare(args.baseline, args.names, args.repeat, same_bench=args.same_bench)
        return
    names = selected(sorted(m.name for m in pkgutil.iter_modules(bench.__path__) if m.name.startswith("bench_")),
                     args.names)
    for name in names:
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        importlib.import_module(f"bench.{name}").run()
        print(f"   ({time.perf_counter() - start:.1f} s)", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
