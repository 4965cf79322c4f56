"""``make run``: the main job on the built-in default store and objects.

A few rounds of the paper's loop on rivella and box, as a user would type them:

    gmctl plan --object rivella -n 20 --seed S | gmctl execute --physics
    gmctl plan --object box     -n 20 --seed S | gmctl execute --physics
    gmctl dream
then ``gmctl report``. The store is ``./store`` (or ``GMCTL_STORE``), bootstrapped
if empty; ``GMCTL_RUN_ROUNDS`` sets the rounds (default 3), ``GMCTL_RUN_GRASPS`` the
grasps per object and round (default 20, i.e. |M_E| = 40 as in the paper).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

OBJECTS = ("rivella", "box")


def _gmctl(*args) -> list[str]:
    return [sys.executable, "-m", "gmctl", *args]


def _pipeline(plan_args, store) -> int:
    """``gmctl plan ... | gmctl execute``; returns the worst exit code."""
    plan = subprocess.Popen(_gmctl("plan", "--store", store, *plan_args), stdout=subprocess.PIPE)
    execute = subprocess.Popen(_gmctl("execute", "--store", store, "--physics"), stdin=plan.stdout,
                               stdout=subprocess.DEVNULL)
    assert plan.stdout is not None   # stdout=PIPE
    plan.stdout.close()
    execute.wait()
    plan.wait()
    # exit 1 from plan only says some grasp was not valid: the loop goes on
    return max(execute.returncode, plan.returncode if plan.returncode != 1 else 0)


def main() -> int:
    store = os.environ.get("GMCTL_STORE", "store")
    rounds = int(os.environ.get("GMCTL_RUN_ROUNDS", "3"))
    grasps = int(os.environ.get("GMCTL_RUN_GRASPS", "20"))
    start = time.perf_counter()
    for round_index in range(rounds):
        for k, name in enumerate(OBJECTS):
            seed = 1000 * round_index + k
            print(f"== round {round_index + 1}/{rounds}: gmctl plan --object {name} -n {grasps} "
                  f"--seed {seed} | gmctl execute --physics", file=sys.stderr, flush=True)
            code = _pipeline(["--object", name, "-n", str(grasps), "--seed", str(seed)], store)
            if code:
                return code
        print(f"== round {round_index + 1}/{rounds}: gmctl dream", file=sys.stderr, flush=True)
        code = subprocess.call(_gmctl("dream", "--store", store, "--seed", str(round_index), "--wait", "600"))
        if code:
            return code
    print("== gmctl report", file=sys.stderr, flush=True)
    code = subprocess.call(_gmctl("report", "--store", store))
    print(f"== done in {time.perf_counter() - start:.0f} s; the store is {store}/", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
