"""numba's ``njit`` for the core's kernels, with the on-disk cache keyed on every kernel source.

numba's cache is keyed on the compiled function's own source file only, so a change in a kernel
it calls (dynamics, the element laws) would load a stale build.  The cache directory is keyed on
the content of every kernel source instead (a user's NUMBA_CACHE_DIR wins).  It is set here, on
first use by a kernel module, rather than when ``hwm_sim`` is imported, so that what needs no
kernel (``hwm summary``, ``export``, the message layer) does not pay numba's import.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba.core.config
from numba import njit

_KERNELS = ("layout.py", "dynamics.py", "integrator.py", "damper_law.py", "spring_law.py", "sensors/scan_kernel.py",
            "control/law_kernel.py", "control/loop_kernel.py")


def _kernel_cache_dir() -> str:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b"".join((here / name).read_bytes() for name in _KERNELS)).hexdigest()[:16]
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hwm_sim" / "numba"
    return str(base / digest)


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.core.config.CACHE_DIR = _kernel_cache_dir()

__all__ = ["njit"]
