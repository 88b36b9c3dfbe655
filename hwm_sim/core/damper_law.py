"""Friction damper law: Tustin force-velocity relation, thesis eq. (2.22)/(2.26).

f(V) = C0 sgn V + C1 V + C2 sgn V exp(-|V| / C3) resists the damper's extension velocity V.
Parameter row: the ``DAMPER_*`` fields of :mod:`hwm_sim.core.layout` (C0..C3, the sgn
regularisation speed, the clamp flag, a semi-active command and the end-mount bushing stiffness,
0 = rigid end mounts).  ``command`` < 0 (``PASSIVE``) is the stock passive damper; ``command`` >= 0 makes it a
semi-active damper whose friction level (N) the controller sets.  The rows are built in
:mod:`hwm_sim.core.model`, which must not import numba (see :mod:`hwm_sim.core.kernels`).
"""
from __future__ import annotations

import math

from hwm_sim.core.jit import njit
from hwm_sim.core.layout import (
    DAMPER_C0,
    DAMPER_C1,
    DAMPER_C2,
    DAMPER_C3,
    DAMPER_CLAMPED,
    DAMPER_COMMAND,
    DAMPER_SIGN_REG,
    PASSIVE,
)


@njit(cache=True, inline="always", error_model="numpy")
def smooth_sign(v, v_reg):
    """sgn(V) regularised as tanh(V / v_reg): Coulomb friction without an infinite slope."""
    return math.tanh(v / v_reg)


@njit(cache=True, error_model="numpy")
def tustin_force(v, c0, c1, c2, c3, v_reg, clamped):
    """Damper resistance f(V) in N (same sign as V when dissipative).

    The law was fitted on 0.096-0.40 m/s and gives C0 + C2 = -7.8 N as V -> 0+: below about
    6 mm/s it pushes ALONG the motion, which turns the rest pose into a self-excited
    oscillation of millimetres.  ``clamped`` (the default in config) zeroes the force
    wherever it would push along the motion, as a real friction damper never does;
    ``clamped = 0`` keeps the law exactly as fitted.
    """
    f = smooth_sign(v, v_reg) * (c0 + c2 * math.exp(-abs(v) / c3)) + c1 * v
    if clamped != 0.0 and f * v < 0.0:
        return 0.0
    return f


@njit(cache=True, error_model="numpy")
def damper_force(v, row):
    """Force of a damper row: passive Tustin or, with a command, a controlled friction level."""
    if row[DAMPER_COMMAND] >= 0.0:
        return row[DAMPER_COMMAND] * smooth_sign(v, row[DAMPER_SIGN_REG])
    return tustin_force(v, row[DAMPER_C0], row[DAMPER_C1], row[DAMPER_C2], row[DAMPER_C3], row[DAMPER_SIGN_REG],
                        row[DAMPER_CLAMPED])


# PASSIVE is defined in the layout (the model builds rows without numba) and named here too, with
# the law whose command it is
__all__ = ["PASSIVE", "damper_force", "smooth_sign", "tustin_force"]
