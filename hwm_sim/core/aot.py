"""The ahead-of-time build of the kernels the core calls from Python, kept in the cache like numba's.

numba's import and first cached call cost ~0.5 s of CPU (it loads its typing and lowering
registries, which import scipy.linalg): more than a 15 s ``hwm simulate`` run itself.  The same
kernel sources compiled once by numba's pycc into a C extension module load in about a
millisecond and need neither numba nor scipy at run time.  :mod:`hwm_sim.core.kernels` calls
this build when it is there and numba's JIT when it is not.

The module is kept in ``$XDG_CACHE_HOME/hwm_sim/aot/<key>/`` (:mod:`hwm_sim.core.kernel_cache`),
the key covering every kernel source, this module and :mod:`.aot_build` (signatures, flags),
numba's release, NumPy's version and the interpreter's extension suffix (Python version and
platform).  When it is missing, the first process that needs a kernel builds it in a
subprocess (a line on stderr says so; ~15 s), in a folder beside its place that is renamed into
place when complete: a reader sees a whole build or none, and of two builders at once one's
folder wins and the other's is dropped.  A build that fails (no C compiler, no pycc) leaves a
note ``<key>.failed`` with its output, so later runs go to the JIT at once instead of failing the
same build again; ``hwm build-kernels`` retries.  ``HWM_SIM_KERNELS=jit`` skips this build.
"""
from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from hwm_sim.core.errors import CoreError
from hwm_sim.core.kernel_cache import CORE, cache_root, kernel_digest

MODULE = "hwm_sim_kernels"
SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]     # e.g. .cpython-311-x86_64-linux-gnu.so
KERNELS_ENV = "HWM_SIM_KERNELS"                         # "jit": never use (or build) this module

# argument types in numba's spelling.  Arrays are of any layout ('A'): the compiled wrapper checks
# neither layout nor dtype nor dimensions, so :mod:`.kernels` checks dtype and dimensions before
# a call, and a contiguous layout declared here would misread a strided view.
F0, I0 = "float64", "int64"          # scalars
F1, F2, F3, I1 = "float64[:]", "float64[:, :]", "float64[:, :, :]", "int64[:]"


@dataclass(frozen=True)
class Export:
    """A kernel of the module: the function ``name`` of ``source`` compiled for ``args``."""
    source: str                # the module that defines it (the JIT's dispatcher)
    name: str
    returns: str
    args: tuple[str, ...]

    @property
    def signature(self) -> str:
        return f"{self.returns}({', '.join(self.args)})"


# what the rest pose (Model.static_load), Simulator.advance and RigSensorModel.process pass
_MODEL = (F1, F2, F2, I1, F2, F2, F2, F2, F1)          # Model.kernel_args()
EXPORTS = (
    Export("hwm_sim.core.dynamics", "derivatives", "void", (F1, F0, F0, F0, F0, *_MODEL, F1, F2, F1)),
    Export("hwm_sim.core.integrator", "integrate", F1, (F1, F0, I0, I0, F2, *_MODEL, F2, F3, F2)),
    Export("hwm_sim.core.sensors.scan_kernel", "scan_chunk", "void",
           (I1, F3, I1, F1, F2, F2, F1, F2, F2, F2, F2, F1, F1, F2, F1, F1, F2, F1, F2, F2, F3, F2, F2, F3, F1, F1)),
)


class AotUnavailable(CoreError):
    """The ahead-of-time kernels cannot be built or loaded here."""


def _numba_release() -> bytes:
    """numba's version stamp (its ``_version.py``, which each release rewrites), read without
    importing numba; importlib.metadata would cost ~35 ms."""
    spec = importlib.util.find_spec("numba")
    if spec is None or spec.origin is None:
        return b"no numba"
    stamp = Path(spec.origin).with_name("_version.py")
    return stamp.read_bytes() if stamp.exists() else spec.origin.encode()


def build_key() -> str:
    """The cache key of the module for the sources, numba, NumPy and interpreter of this process."""
    return kernel_digest((CORE / "aot.py").read_bytes(), (CORE / "aot_build.py").read_bytes(), _numba_release(),
                         np.__version__.encode(), SUFFIX.encode())


def aot_dir() -> Path:
    return cache_root() / "aot"


def module_path(key: str) -> Path:
    return aot_dir() / key / f"{MODULE}{SUFFIX}"


def _failure_note(key: str) -> Path:
    return aot_dir() / f"{key}.failed"


def build(key: str | None = None, log=None) -> Path:
    """Build the module for ``key`` (default :func:`build_key`) unless it is there; returns its
    path.  Raises :class:`AotUnavailable` with the reason when the build fails, and leaves the
    failure note (with the build's output) that :func:`load` heeds."""
    key = key or build_key()
    path = module_path(key)
    if path.exists():
        return path
    log = log or (lambda msg: print(msg, file=sys.stderr))
    try:
        aot_dir().mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=aot_dir()))
    except OSError as exc:
        raise AotUnavailable(f"cannot write the kernel cache {aot_dir()}: {exc}") from None
    log(f"hwm_sim: compiling the kernels ahead of time into {path.parent} (once per change of them, ~15 s)")
    t0 = time.perf_counter()
    try:
        # a subprocess: numba and LLVM stay out of this process, and the compilers' temporary
        # files go to the staging folder (TMPDIR), not to the system's
        scratch = staging / "tmp"
        scratch.mkdir()
        env = {**os.environ, "TMPDIR": str(scratch),
               "PYTHONPATH": os.pathsep.join([str(CORE.parent.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
        proc = subprocess.run([sys.executable, "-m", "hwm_sim.core.aot_build", key, str(staging)], env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            output = (proc.stdout + proc.stderr).strip()
            reason = output.splitlines()[-1] if output else f"exit status {proc.returncode}"
            _failure_note(key).write_text(f"{reason}\n\n{output}\n")
            raise AotUnavailable(f"building the ahead-of-time kernels failed: {reason} "
                                 f"(output in {_failure_note(key)})")
        shutil.rmtree(scratch)
        try:
            staging.rename(path.parent)
        except OSError:
            if not path.exists():        # not another builder's whole folder in place: a real error
                raise
    except OSError as exc:
        raise AotUnavailable(f"cannot write the kernel cache {aot_dir()}: {exc}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    log(f"hwm_sim: compiled the kernels in {time.perf_counter() - t0:.0f} s")
    return path


def retry_build(log=None) -> Path:
    """:func:`build`, forgetting an earlier failure (``hwm build-kernels``)."""
    key = build_key()
    _failure_note(key).unlink(missing_ok=True)
    return build(key, log)


def _import(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(MODULE, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_lock = threading.Lock()
_loaded: list[ModuleType | None] = []      # once per process: [module] or [None]


def load() -> ModuleType | None:
    """The module for this process's sources, built first if missing; None, said once on stderr,
    when it cannot be had (then the kernels run on numba's JIT), or when ``HWM_SIM_KERNELS=jit``."""
    with _lock:
        if not _loaded:
            _loaded.append(_load())
        return _loaded[0]


def _load() -> ModuleType | None:
    if os.environ.get(KERNELS_ENV) == "jit":
        return None
    key = build_key()
    note = _failure_note(key)
    try:
        if note.exists():
            raise AotUnavailable(f"an earlier build failed: {note.read_text().splitlines()[0]} "
                                 f"(see {note}; hwm build-kernels retries)")
        return _import(build(key))
    except (AotUnavailable, ImportError, OSError) as exc:
        print(f"hwm_sim: running the kernels on numba's JIT: {exc}", file=sys.stderr)
        return None
