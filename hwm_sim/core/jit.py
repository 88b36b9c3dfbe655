"""numba's ``njit`` for the core's kernels, with the on-disk cache keyed on every kernel source.

The cache directory is ``$XDG_CACHE_HOME/hwm_sim/numba/<digest of the kernel sources>``
(:mod:`hwm_sim.core.kernel_cache`; a user's NUMBA_CACHE_DIR wins).  It is set here, on first
use by a kernel module, rather than when ``hwm_sim`` is imported, so that what needs no kernel
(``hwm summary``, ``export``, the message layer) does not pay numba's import; what calls the
kernels from Python goes through :mod:`hwm_sim.core.kernels`, which imports this module only
when the ahead-of-time build is missing.

The kernels the replay runs (dynamics, element laws, integrator, scans) are compiled with NumPy's
error model (``error_model="numpy"``; :mod:`hwm_sim.core.aot_build` sets it for the ahead-of-time
build): a division by zero gives inf or NaN instead of raising.  Under Python's model every
division can raise, and the checks and error paths that needs kept LLVM from optimising the
RK4 loop: a 15 s run takes 0.56-0.61 of the time with results the same to the bit
(``bench/bench_physics.py --baseline``).  Their divisors are what config validation keeps
positive (masses, the law's C3 and regularisation speed), guarded (resolutions, the bushing's
sliding level) or lengths and norms of a state, which a zero would have made a traceback from
inside a kernel; a NaN from a diverging run is what their callers check for.  The controller
kernels keep Python's model.
"""
from __future__ import annotations

import os

import numba.core.config
from numba import njit

from hwm_sim.core.kernel_cache import cache_root, kernel_digest

if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.core.config.CACHE_DIR = str(cache_root() / "numba" / kernel_digest())

__all__ = ["njit"]
