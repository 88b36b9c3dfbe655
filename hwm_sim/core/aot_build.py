"""Compiles :data:`hwm_sim.core.aot.EXPORTS` with numba's pycc into one C extension module.

    python -m hwm_sim.core.aot_build KEY DIR

is what :func:`hwm_sim.core.aot.build` runs in a subprocess: the module goes into ``DIR`` (the
staging folder that is then renamed into the cache).  ``KEY`` is the key the caller computed;
a build of other sources than the caller's (another ``hwm_sim`` first on this interpreter's
path) is refused rather than filed under the caller's key.
"""
from __future__ import annotations

import importlib
import sys
import traceback
from unittest import mock


def build(out_dir: str) -> None:
    from numba.core.compiler import Flags
    from numba.pycc import CC, compiler

    from hwm_sim.core.aot import EXPORTS, MODULE, SUFFIX

    class KernelFlags(Flags):
        """pycc's flags with the GIL released inside the compiled call and NumPy's error model, as
        the JIT's ``nogil=True, error_model="numpy"`` give the integrator and the scans (batches
        run on a thread pool, :mod:`hwm_sim.core.batch`; :mod:`hwm_sim.core.jit` says why the
        error model); pycc has no option for either."""

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.release_gil = True
            self.error_model = "numpy"

    cc = CC(MODULE)
    cc.output_dir = out_dir
    cc.output_file = MODULE + SUFFIX
    for export in EXPORTS:
        # the function as written (py_func), not the JIT's dispatcher: the same source, compiled
        # here for the declared types; the kernels it calls are compiled into the module with it
        kernel = getattr(importlib.import_module(export.source), export.name)
        cc.export(export.name, export.signature)(kernel.py_func)
    with mock.patch.object(compiler, "Flags", KernelFlags):
        cc.compile()


def main(argv: list[str]) -> int:
    from hwm_sim.core.aot import build_key

    key, out_dir = argv
    if build_key() != key:
        print(f"the kernel sources on this interpreter's path ({__file__}) are not the caller's "
              f"(key {build_key()}, not {key})", file=sys.stderr)
        return 1
    try:
        build(out_dir)
    except ImportError as exc:          # pycc needs setuptools (distutils); a numba without pycc
        print(f"numba's pycc is unavailable: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:            # a compiler's error: the traceback for the failure note, then
        traceback.print_exc()           # one line, the reason the caller reports
        print(f"{type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
