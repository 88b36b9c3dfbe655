"""numba's ``njit`` for the core's kernels, with the on-disk cache keyed on every kernel source.

The cache directory is ``$XDG_CACHE_HOME/hwm_sim/numba/<digest of the kernel sources>``
(:mod:`hwm_sim.core.kernel_cache`; a user's NUMBA_CACHE_DIR wins).  It is set here, on first
use by a kernel module, rather than when ``hwm_sim`` is imported, so that what needs no kernel
(``hwm summary``, ``export``, the message layer) does not pay numba's import; what calls the
kernels from Python goes through :mod:`hwm_sim.core.kernels`, which imports this module only
when the ahead-of-time build is missing.
"""
from __future__ import annotations

import os

import numba.core.config
from numba import njit

from hwm_sim.core.kernel_cache import cache_root, kernel_digest

if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.core.config.CACHE_DIR = str(cache_root() / "numba" / kernel_digest())

__all__ = ["njit"]
