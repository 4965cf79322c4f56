"""Heavy libraries imported at their first use, not when a gmctl module is (start-up time).

scikit-learn (with the scipy.stats it pulls in) takes 0.7-1.0 s to import. A planning process
needs it only to build an object's hierarchy (k-means, cached in the store after the first plan)
or to dream (the GMM), yet every ``gmctl plan`` and ``ik`` imported it. :class:`LazyModule`
stands for such a module at module level and imports it at the first attribute access: the
import statements of gmctl stay at the top of their modules (``tests/test_layers.py``), and the
modules that use it (``planner.hfts``, ``manifold.gmm``) name what they defer. A gmctl module that
pulls in heavy libraries may be deferred too (``workflow.report`` defers the planner and the
plots); the layer check of ``tests/test_layers.py`` reads ``LazyModule("gmctl.x")`` as an import.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class LazyModule:
    """A module, imported at the first access of one of its attributes.

    Parameters
    ----------
    name : str
        The module's dotted name (e.g. ``"sklearn.cluster"``).
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def load(self) -> ModuleType:
        """The module, imported now if it was not yet."""
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attribute: str) -> Any:
        return getattr(self.load(), attribute)

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<LazyModule {self._name!r}, {state}>"
