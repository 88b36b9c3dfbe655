"""The compiled kernels the core calls from Python: the force balance of the rest pose
(:func:`derivatives`), the integrator (:func:`integrate`) and the DAQ's scans (:func:`scan_chunk`).

Each is the ahead-of-time build of :mod:`hwm_sim.core.aot` when it can be had, else numba's JIT
dispatcher of the same function: one source compiled two ways, and the two agree to the bit
(``tests/test_aot.py``).  Through the ahead-of-time build nothing here imports numba or scipy,
which is most of what ``hwm simulate`` paid before its first step.  Which build a process uses
is decided at its first call, once.  Compiled code that calls these kernels (the closed loop)
takes numba's functions from their modules directly.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np

from hwm_sim.core import aot


class _Kernel:
    """One kernel of :data:`hwm_sim.core.aot.EXPORTS`, bound to a build at its first call."""

    def __init__(self, export: aot.Export):
        self.export = export
        self._call: Callable[..., Any] | None = None

    def __call__(self, *args):
        return (self._call or self._bind())(*args)

    def _jit(self) -> Callable[..., Any]:
        return getattr(importlib.import_module(self.export.source), self.export.name)

    def _bind(self) -> Callable[..., Any]:
        module = aot.load()
        if module is None:
            self._call = self._jit()
            return self._call
        compiled = getattr(module, self.export.name)
        # (position, dtype, dimensions) of each array argument
        arrays = [(i, np.dtype(t.split("[")[0]), t.count(":")) for i, t in enumerate(self.export.args) if "[" in t]
        n_args = len(self.export.args)

        def call(*args):
            # the compiled wrapper takes any array for any array argument and would read its
            # memory as the declared type: other arguments (the JIT would compile them a
            # specialisation of their own) go to the JIT
            if len(args) != n_args or not all(isinstance(a := args[i], np.ndarray) and a.ndim == ndim
                                              and a.dtype == dtype for i, dtype, ndim in arrays):
                return self._jit()(*args)
            return compiled(*args)

        self._call = call
        return call


_KERNELS = {export.name: _Kernel(export) for export in aot.EXPORTS}
derivatives = _KERNELS["derivatives"]
integrate = _KERNELS["integrate"]
scan_chunk = _KERNELS["scan_chunk"]
