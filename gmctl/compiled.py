"""numba's ``njit`` as gmctl compiles its kernels (Q1's facet scan, the forest's prediction, the
post-optimisation).

``cache=True`` keeps the machine code beside the kernel's module, so only the first process after
an install compiles (``make install`` does it once: ``python -m gmctl.planner.compile_kernels``).
Where numba finds no writable place for its cache it refuses ``cache=True`` at decoration; the
kernel is then compiled in each process instead of failing at import.
"""

from __future__ import annotations

from typing import Callable

import numba


def compiled(function: Callable) -> Callable:
    """``numba.njit(cache=True, nogil=True)``, without the cache where it has no writable place."""
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError:
        return numba.njit(nogil=True)(function)
