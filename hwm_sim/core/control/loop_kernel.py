"""The whole closed loop of one run in compiled code: actuator -> physics chunk -> DAQ scans ->
built-in law, once per control period, with no Python between periods.

The same steps as the Python loop of :func:`~hwm_sim.core.control.closed_loop.closed_loop_run`
(which plugin controllers still take), from the same functions: :func:`actuate`,
:func:`~hwm_sim.core.integrator.integrate`, :func:`~hwm_sim.core.sensors.scan_kernel.scan` and
:func:`~hwm_sim.core.control.law_kernel.run_law`.  What the Python loop did per period in
NumPy calls (~10 us each) is the bulk of its cost, not the physics.
"""
from __future__ import annotations

import numpy as np

from hwm_sim.core.control.law_kernel import actuate, run_law
from hwm_sim.core.integrator import integrate
from hwm_sim.core.jit import njit
from hwm_sim.core.layout import CAB_DISP, DAMPER_COMMAND, OMEGA_BODY, PASSIVE, POS, QUAT
from hwm_sim.core.sensors.scan_kernel import scan

P0, Q0, W0, CAB0 = POS.start, QUAT.start, OMEGA_BODY.start, CAB_DISP.start


@njit(cache=True, nogil=True)
def run_loop(y, dt, out_every, per_chunk, n_chunks, drum, body, inertia, inertia_inv, kind, tub_pts, cab_pts, rows,
             rest_force, dof_mask, damper_rows, act, act_state, decimate, lc_idx, rest_fx, rest_pos, points, gains, sp,
             hp_zi, hp_started, noise_lc, noise_lvdt, noise_acc, scan_ns, law, lp, lmat, lst,
             out_state, out_force, out_accel, rig_lc, rig_lvdt, rig_acc, rig_angle, rig_speed, out_levels):
    """Run ``n_chunks`` control periods of ``per_chunk`` truth samples from state ``y``.

    ``drum`` holds each period's drum table (see :func:`~hwm_sim.core.simulator.drum_table`);
    ``act`` = (min level, max level, time constant); ``scan_ns`` the DAQ scans' stamps;
    outputs one row per truth sample (``out_*``), per scan (``rig_*``) and per period
    (``out_levels``, NaN = passive).  Returns the final state.
    """
    n_steps = per_chunk * out_every
    n_el, n_state, n_d = kind.shape[0], y.shape[0], damper_rows.shape[0]
    cs = np.empty((per_chunk, n_state))
    cf = np.empty((per_chunk, n_el, 3))
    ca = np.empty((per_chunk, 6))
    commands = np.full(n_d, np.nan)
    held = np.empty(n_d)
    omega = np.empty(3)
    period = per_chunk * out_every * dt
    for k in range(n_chunks):
        actuate(commands, act_state, act[0], act[1], act[2], period, held)
        for d in range(n_d):
            out_levels[k, d] = held[d]
            rows[damper_rows[d], DAMPER_COMMAND] = PASSIVE if np.isnan(held[d]) else max(0.0, held[d])
        y = integrate(y, dt, n_steps, out_every, drum[k], body, inertia, inertia_inv, kind, tub_pts, cab_pts, rows,
                      rest_force, dof_mask, cs, cf, ca)
        s0, s1 = -1, -1
        for i in range(per_chunk):
            g = k * per_chunk + i
            out_state[g, :] = cs[i]
            out_force[g, :, :] = cf[i]
            out_accel[g, :] = ca[i]
            if (g + 1) % decimate:
                continue
            s = (g + 1) // decimate - 1
            s0 = s if s0 < 0 else s0
            s1 = s + 1
            st = cs[i]
            qw, qx, qy, qz = st[Q0], st[Q0 + 1], st[Q0 + 2], st[Q0 + 3]
            # angular velocity in cabinet axes: R(q) w_body
            w0, w1, w2 = st[W0], st[W0 + 1], st[W0 + 2]
            omega[0] = (1 - 2 * (qy * qy + qz * qz)) * w0 + 2 * (qx * qy - qw * qz) * w1 + 2 * (qx * qz + qw * qy) * w2
            omega[1] = 2 * (qx * qy + qw * qz) * w0 + (1 - 2 * (qx * qx + qz * qz)) * w1 + 2 * (qy * qz - qw * qx) * w2
            omega[2] = 2 * (qx * qz - qw * qy) * w0 + 2 * (qy * qz + qw * qx) * w1 + (1 - 2 * (qx * qx + qy * qy)) * w2
            jd = 2 * out_every * (i + 1)
            rig_angle[s], rig_speed[s] = scan(
                cf[i], lc_idx, rest_fx, st[P0:P0 + 3], st[CAB0:CAB0 + 3], rest_pos, ca[i, 0:3], ca[i, 3:6], omega,
                qx, qy, qz, qw, drum[k, 0, jd], drum[k, 1, jd], points, gains, sp, hp_zi, hp_started, noise_lc[s],
                noise_lvdt[s], noise_acc[s], rig_lc[s], rig_lvdt[s], rig_acc[s])
        if s0 >= 0:
            run_law(law, lp, lmat, lst, scan_ns, rig_lvdt, rig_acc, rig_angle, rig_speed,
                    s0, s1, commands)
    return y
