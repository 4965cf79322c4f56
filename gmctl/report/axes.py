"""Axis conventions shared by the report's plots (``--plot``) and the paper's figures (``--paper``)."""

from __future__ import annotations

from typing import Any

from matplotlib.ticker import MaxNLocator


def integer_generations(ax: Any) -> None:
    """Generation ticks on whole numbers, the view at least two generations wide.

    A view narrower than two generations (one or two points) is widened evenly on both sides,
    so it keeps every point and shows at least one whole-numbered tick per point.
    """
    low, high = ax.get_xlim()
    if high - low < 2:
        pad = (2 - (high - low)) / 2
        ax.set_xlim(low - pad, high + pad)
    # steps of 1, 2, 5 or 10 (x a power of ten): 0, 20, 40 ... rather than 0, 15, 30 ...
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
