"""Fixed-step classical Runge-Kutta (RK4) integration of :mod:`hwm_sim.core.dynamics`.

Fixed step because the rig is sampled at a fixed DAQ rate and because a compiled fixed
step is what makes thousands of runs affordable; the validation compares it against
scipy's adaptive DOP853 and step halving.  The drum is tabulated at half steps beforehand
(``drum[:, j]`` at t0 + j dt/2, see :func:`hwm_sim.core.simulator.drum_table`), so the loop never leaves
compiled code.  ``nogil`` lets a thread pool use both cores for batches.
"""
from __future__ import annotations

import math

import numpy as np

from hwm_sim.core.dynamics import derivatives
from hwm_sim.core.jit import njit


@njit(cache=True, nogil=True, error_model="numpy")
def integrate(y0, dt, n_steps, out_every, drum, body, inertia, inertia_inv, kind, tub_pts, cab_pts, rows,
              rest_force, dof_mask, out_state, out_force, out_accel):
    """Advance ``y0`` by ``n_steps`` of ``dt``; every ``out_every`` steps write the state,
    element forces on the cabinet and CoM accelerations at that instant (row k is the
    state after (k + 1) * out_every steps).  Returns the final state.

    The outputs at a sample are those of the next step's first stage (same state, same
    time), so recording costs no extra force evaluation except after the last step.
    """
    n_el = kind.shape[0]
    # sized from the state itself, not a compile-time constant, so that a cached build of this
    # function can never disagree with the state layout of :mod:`hwm_sim.core.dynamics`
    n_state = y0.shape[0]
    y = y0.copy()
    k1, k2, k3, k4 = np.empty(n_state), np.empty(n_state), np.empty(n_state), np.empty(n_state)
    tmp = np.empty(n_state)
    fel1, acc1 = np.empty((n_el, 3)), np.empty(6)
    fel, acc = np.empty((n_el, 3)), np.empty(6)
    n_out = n_steps // out_every
    for i in range(n_steps + 1):
        j = 2 * i
        derivatives(y, drum[0, j], drum[1, j], drum[2, j], drum[3, j], body, inertia, inertia_inv, kind, tub_pts,
                    cab_pts, rows, rest_force, dof_mask, k1, fel1, acc1)
        if i > 0 and i % out_every == 0 and i // out_every <= n_out:
            k = i // out_every - 1
            out_state[k, :] = y
            out_force[k, :, :] = fel1
            out_accel[k, :] = acc1
        if i == n_steps:
            break
        for m in range(n_state):
            tmp[m] = y[m] + 0.5 * dt * k1[m]
        derivatives(tmp, drum[0, j + 1], drum[1, j + 1], drum[2, j + 1], drum[3, j + 1], body, inertia, inertia_inv,
                    kind, tub_pts, cab_pts, rows, rest_force, dof_mask, k2, fel, acc)
        for m in range(n_state):
            tmp[m] = y[m] + 0.5 * dt * k2[m]
        derivatives(tmp, drum[0, j + 1], drum[1, j + 1], drum[2, j + 1], drum[3, j + 1], body, inertia, inertia_inv,
                    kind, tub_pts, cab_pts, rows, rest_force, dof_mask, k3, fel, acc)
        for m in range(n_state):
            tmp[m] = y[m] + dt * k3[m]
        derivatives(tmp, drum[0, j + 2], drum[1, j + 2], drum[2, j + 2], drum[3, j + 2], body, inertia, inertia_inv,
                    kind, tub_pts, cab_pts, rows, rest_force, dof_mask, k4, fel, acc)
        for m in range(n_state):
            y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
        norm = math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6])
        for m in range(3, 7):
            y[m] /= norm
    return y
