"""Where the core's compiled kernels are kept, and the digest of their sources that keys them.

numba's cache is keyed on the compiled function's own source file only, so a change in a kernel
it calls (dynamics, the element laws) would load a stale build; both builds of the kernels,
numba's JIT cache (:mod:`hwm_sim.core.jit`) and the ahead-of-time module (:mod:`hwm_sim.core.aot`),
are therefore kept in folders named after the content of every kernel source, under
``$XDG_CACHE_HOME/hwm_sim/`` (default ``~/.cache``).  Reading the sources imports nothing, so
this module is free to use on start-up paths that must not import numba.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

CORE = Path(__file__).resolve().parent
# every module numba compiles, and the layout whose names it compiles in as literals
KERNEL_SOURCES = ("layout.py", "dynamics.py", "integrator.py", "damper_law.py", "spring_law.py",
                  "sensors/scan_kernel.py", "control/law_kernel.py", "control/loop_kernel.py")


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/hwm_sim`` (default ``~/.cache/hwm_sim``)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hwm_sim"


def kernel_digest(*extra: bytes) -> str:
    """16 hex digits of the SHA-256 of every kernel source, then ``extra``."""
    sources = b"".join((CORE / name).read_bytes() for name in KERNEL_SOURCES)
    return hashlib.sha256(sources + b"".join(extra)).hexdigest()[:16]
