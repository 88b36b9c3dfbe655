"""A damped Newton solver for the small square systems of the core (the rest pose).

scipy.optimize costs more to import (~0.1 s of CPU, most of what ``hwm simulate`` pays beyond
numba) than the rest pose costs to solve, and the pose is a smooth, well-conditioned root
problem of at most six unknowns: Newton with a forward-difference Jacobian and a backtracking
step converges in a few iterations.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hwm_sim.core.errors import CoreError

_EPS = np.finfo(float).eps
_STEP = np.sqrt(_EPS)      # forward-difference step relative to max(1, |x|), as scipy's '2-point'


class NoConvergence(CoreError):
    """Newton's method stopped before the residual was down to rounding."""


@dataclass(frozen=True)
class Root:
    """Where :func:`solve_root` stopped: the point, its residual and how many evaluations it took."""
    x: np.ndarray
    residual: np.ndarray
    evaluations: int


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, f: np.ndarray) -> np.ndarray:
    jac = np.empty((len(f), len(x)))
    for i in range(len(x)):
        h = _STEP * max(1.0, abs(x[i]))
        xh = x.copy()
        xh[i] += h
        jac[:, i] = (fun(xh) - f) / (xh[i] - x[i])
    return jac


def solve_root(fun: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, *, max_iterations: int = 50,
               what: str = "system") -> Root:
    """A root of ``fun`` near ``x0``, to rounding: iterates until a full Newton step no longer
    lowers the residual's norm.

    Each step solves J dx = -f in the least-squares sense (a singular direction takes no step)
    and is halved until the residual's norm drops; when no halving lowers it and the step is at
    rounding level, ``x`` is as close to the root as the residual's rounding allows.  Raises
    :class:`NoConvergence` (naming ``what``) when a step that is not at rounding level lowers
    nothing (a minimum of the residual that is no root) or after ``max_iterations`` steps.
    """
    x = np.array(x0, dtype=float)
    f = np.asarray(fun(x), dtype=float)
    evaluations = 1
    norm = float(np.linalg.norm(f))
    for _ in range(max_iterations):
        if norm == 0.0:
            break
        jac = _jacobian(fun, x, f)
        evaluations += len(x)
        step = np.linalg.lstsq(jac, -f, rcond=None)[0]
        dx = step
        for _halving in range(10):
            x_new = x + dx
            f_new = np.asarray(fun(x_new), dtype=float)
            evaluations += 1
            norm_new = float(np.linalg.norm(f_new))
            if norm_new < norm:
                break
            dx = dx / 2
        else:
            if np.any(np.abs(step) > _STEP * np.maximum(1.0, np.abs(x))):
                raise NoConvergence(f"{what}: no step along Newton's direction lowers the residual "
                                    f"(norm {norm:.3g}): no root near the start")
            break                       # the full step is at rounding level and lowers nothing: at the root
        x, f, norm = x_new, f_new, norm_new
        if np.all(np.abs(dx) <= _EPS * np.maximum(1.0, np.abs(x))):
            break                       # the step is below the resolution of x
    else:
        raise NoConvergence(f"{what}: Newton's method did not converge in {max_iterations} steps "
                            f"(residual norm {norm:.3g})")
    return Root(x, f, evaluations)
