"""Suspension spring law: tension along the current line between its two attachment points.

The thesis measured a linear spring, k = 5652 N/m (§2.3.1); ``k3`` adds an optional cubic
hardening (> 0) or softening (< 0) term.  The geometric nonlinearity comes from the line of
action turning with the tub, which the element geometry handles, not this law.
Parameter row: the ``SPRING_*`` fields of :mod:`hwm_sim.core.layout` (k, free length, k3), built in
:mod:`hwm_sim.core.model`.
"""
from __future__ import annotations

from hwm_sim.core.jit import njit
from hwm_sim.core.layout import SPRING_FREE_LENGTH, SPRING_K, SPRING_K3


@njit(cache=True, error_model="numpy")
def spring_tension(length, row):
    """Tension (N, > 0 pulls the ends together) of a spring row at ``length``."""
    stretch = length - row[SPRING_FREE_LENGTH]
    return row[SPRING_K] * stretch + row[SPRING_K3] * stretch * stretch * stretch


@njit(cache=True, error_model="numpy")
def spring_energy(length, row):
    """Elastic energy (J) of a spring row at ``length``."""
    stretch = length - row[SPRING_FREE_LENGTH]
    return 0.5 * row[SPRING_K] * stretch * stretch + 0.25 * row[SPRING_K3] * stretch ** 4
