"""Bounded linear least squares through one Jacobian for many residuals.

The diagnosis solves min ||r + J x||^2 within bounds on x for J tall (thousands of features,
tens of parameters), often many times with the same J (one tolerance member after another).
Since ||r + J x||^2 = ||r_out||^2 + ||Q^T r + R x||^2, with
J = Q R its thin QR and r_out the part of r outside J's columns, each solve runs in the
parameters' space once J is factored: the same minimiser, without a factorisation of the
tall matrix per solve (57 of a 6 x 15 s diagnosis's 242 CPU s in a profile had gone to those).
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear


class BoundedLsq:
    """min ||r + J x||^2 over ``lower <= x <= upper`` for any residual r (J: (N, n))."""

    def __init__(self, jac: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        self.jac = jac
        self.bounds = (lower, upper)
        self.q, self.r = np.linalg.qr(jac, mode="reduced")

    def move(self, residual: np.ndarray) -> np.ndarray:
        """The bounded minimiser x."""
        if not self.jac.shape[1]:
            return np.zeros(0)
        return lsq_linear(self.r, -(self.q.T @ residual), bounds=self.bounds).x

    def chi2(self, residual: np.ndarray) -> float:
        """||r + J x||^2 at the bounded minimiser."""
        left = residual + self.jac @ self.move(residual)
        return float(left @ left)
