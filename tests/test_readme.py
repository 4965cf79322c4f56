"""The README's Python examples run as printed (in a folder whose ./store is a small bootstrapped
store, so that the first one plans at once instead of bootstrapping 10^5 samples)."""

from __future__ import annotations

import ast
import contextlib
import io
import re
from pathlib import Path

from helpers import copy_small_store

from gmctl.store import Store

README = Path(__file__).resolve().parent.parent / "README.md"


def python_examples() -> list[str]:
    """The ```python blocks of the README's "From Python" section, in order."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## From Python", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)


def test_the_python_examples_run_and_make_the_generations_they_say(small_store_template, tmp_path, monkeypatch):
    examples = python_examples()
    assert len(examples) == 2
    monkeypatch.chdir(tmp_path)
    copy_small_store(small_store_template, tmp_path / "store")
    printed = []
    for example in examples:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(example, "README.md", "exec"), {"__name__": "readme_example"})
        printed.append(out.getvalue().splitlines())
    # the first example's dream: generation 1 (as its comment says), from the grasps it executed
    (first,) = printed[0]
    assert ast.literal_eval(first)["generation"] == 1
    # the second: the batch its executions wrote, then generation 2
    batch, dreamt = printed[1]
    assert batch in Store("store").experience_batches()
    assert ast.literal_eval(dreamt)["generation"] == 2
    assert Store("store").verify().sound
