"""The built-in control laws and the semi-active actuator, compiled.

One function, :func:`run_law`, holds every built-in law, chosen by its ``LAW_*`` number, so
that the closed loop (:mod:`.loop_kernel`) can run a whole study run without leaving compiled
code, and ``control_node`` gets the same numbers through :meth:`CompiledController.update`
(:mod:`.base`).  Each law reads the scans ``k0 .. k1 - 1`` of the rig arrays, carries its
filter states in ``st`` between calls and writes one level (N) per damper into ``out``; NaN
means "not commanded": the damper runs as the stock passive Tustin damper.

The laws' physics and their parameters are documented with their classes (:mod:`.skyhook`,
:mod:`.clipped`, :mod:`.lqr`, :mod:`.scheduled`); this module is only their
arithmetic.  ``p`` holds the parameters in the order of the class's ``kernel_vector``,
``mat`` one row per damper: its axis (x, y) and, for the LQR, its gain row (4).
"""
from __future__ import annotations

import math

import numpy as np

from hwm_sim.core.jit import njit

LAW_PASSIVE, LAW_SKYHOOK_ONOFF, LAW_SKYHOOK, LAW_GROUNDHOOK, LAW_SCHEDULED, LAW_LQR, LAW_ADAPTIVE = range(7)
# mat columns
M_AXIS, M_GAIN = 0, 2
MAT_COLS = 6
# the tub-motion estimator's slots in st (see estimation.TubMotion)
S_Q, S_VREL, S_VABS, S_LAST_NS, S_HAS_LAST = 0, 2, 4, 6, 7
# the on-off skyhook's own slots (x only)
S_X_VABS, S_X_VREL, S_X_LAST_X, S_X_LAST_NS, S_X_HAS_LAST = 0, 1, 2, 3, 4
# the unbalance estimator's slots, after the tub motion's (see estimation.py)
S_SFG, S_SGG, S_LAST_W, S_ALPHA = 8, 9, 10, 11
S_ACC, S_ACC_RAW = 12, 14                 # two each (x, y)
S_HELD, S_CMD, S_MR, S_REVS, S_LAST_ANGLE, S_MR_EARLY, S_EARLY_SET = 16, 17, 18, 19, 20, 21, 22
STATE_SIZE = 24
# the adaptive schedule's parameter vector p
(A_BANDWIDTH, A_LEAK, A_BETA, A_LOW, A_SWITCH, A_BLEND, A_PRIOR_MR, A_EST_TAU, A_HP_HZ, A_ACT_TAU, A_MASS, A_MIN_REVS,
 A_EST_RPM, A_LO, A_HI, A_K00, A_K01, A_K10, A_K11, A_CAP_RPM, A_FLOOR, A_CEIL, A_FLOOR_RPM, A_EARLY_WEIGHT,
 A_SIZE) = range(25)
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


@njit(cache=True, inline="always")
def blend(rpm, high, low, switch_rpm, blend_rpm):
    """``high`` below the blend, ``low`` above it, linear over ``blend_rpm`` centred on ``switch_rpm``."""
    half = 0.5 * blend_rpm
    if half > 0:
        s = min(1.0, max(0.0, (rpm - (switch_rpm - half)) / (2.0 * half)))
    else:
        s = 1.0 if rpm >= switch_rpm else 0.0
    return (1.0 - s) * high + s * low


@njit(cache=True)
def tub_motion(st, bandwidth_hz, leak_hz, stamp_ns, lvdt, accel, k0, k1):
    """Relative displacement/velocity and absolute velocity (x, y) of the tub CoM, scans k0..k1-1."""
    n_pt = accel.shape[1]
    for k in range(k0, k1):
        ns = float(stamp_ns[k])
        if st[S_HAS_LAST] > 0 and ns > st[S_LAST_NS]:
            dt = (ns - st[S_LAST_NS]) * 1e-9
            gain = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * dt)
            for i in range(2):
                a = 0.0
                for p in range(n_pt):
                    a += accel[k, p, i]
                a /= n_pt
                st[S_VREL + i] += gain * ((lvdt[k, i] - st[S_Q + i]) / dt - st[S_VREL + i])
                st[S_VABS + i] += dt * (a - 2.0 * math.pi * leak_hz * st[S_VABS + i])
        st[S_LAST_NS] = ns
        st[S_HAS_LAST] = 1.0
        st[S_Q], st[S_Q + 1] = lvdt[k, 0], lvdt[k, 1]


@njit(cache=True)
def _onoff(p, st, stamp_ns, lvdt, accel, k0, k1, out):
    on, off, bandwidth_hz, leak_hz = p[0], p[1], p[2], p[3]
    n_pt = accel.shape[1]
    for k in range(k0, k1):
        ns = float(stamp_ns[k])
        x = lvdt[k, 0]
        if st[S_X_HAS_LAST] > 0 and ns > st[S_X_LAST_NS]:
            dt = (ns - st[S_X_LAST_NS]) * 1e-9
            lowpass = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * dt)
            a = 0.0
            for q in range(n_pt):
                a += accel[k, q, 0]
            st[S_X_VABS] += dt * (a / n_pt - 2.0 * math.pi * leak_hz * st[S_X_VABS])
            st[S_X_VREL] += lowpass * ((x - st[S_X_LAST_X]) / dt - st[S_X_VREL])
        st[S_X_LAST_NS], st[S_X_LAST_X], st[S_X_HAS_LAST] = ns, x, 1.0
    # Karnopp: the damper force opposes extension (-v_rel), so it pushes the tub against its
    # absolute velocity exactly when v_abs and the tub's relative velocity agree in sign
    level = on if st[S_X_VABS] * st[S_X_VREL] > 0 else off
    out[:] = level


@njit(cache=True)
def estimate_unbalance(p, st, dt, lvdt_k, accel_k, angle_k, speed_k, axes):
    """One scan of the unbalance estimator (:mod:`.estimation` says what it solves); updates st[S_MR]."""
    w = speed_k
    # drum angular acceleration from the tachometer, low-passed like the velocities
    lowpass = 1.0 - math.exp(-2.0 * math.pi * p[A_BANDWIDTH] * dt)
    st[S_ALPHA] += lowpass * ((w - st[S_LAST_W]) / dt - st[S_ALPHA])
    st[S_LAST_W] = w
    # undo the accelerometers' AC coupling (first-order high-pass, corner A_HP_HZ):
    # x_n = x_n-1 + y_n / a - y_n-1
    a_hp = 1.0 / (1.0 + 2.0 * math.pi * p[A_HP_HZ] * dt)
    n_pt = accel_k.shape[0]
    for i in range(2):
        y = 0.0
        for q in range(n_pt):
            y += accel_k[q, i]
        y /= n_pt
        st[S_ACC + i] += y / a_hp - st[S_ACC_RAW + i]
        st[S_ACC_RAW + i] = y
    # the level the dampers hold: the last command through the actuator's lag
    if p[A_ACT_TAU] > 0:
        st[S_HELD] += (1.0 - math.exp(-dt / p[A_ACT_TAU])) * (st[S_CMD] - st[S_HELD])
    else:
        st[S_HELD] = st[S_CMD]
    # unbalance force = M a + K q + the dampers' friction on the tub reversed (level sgn(e.v) e)
    f0 = p[A_MASS] * st[S_ACC] + p[A_K00] * lvdt_k[0] + p[A_K01] * lvdt_k[1]
    f1 = p[A_MASS] * st[S_ACC + 1] + p[A_K10] * lvdt_k[0] + p[A_K11] * lvdt_k[1]
    for d in range(axes.shape[0]):
        ex, ey = axes[d, M_AXIS], axes[d, M_AXIS + 1]
        v = ex * st[S_VREL] + ey * st[S_VREL + 1]
        sgn = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
        f0 += st[S_HELD] * sgn * ex
        f1 += st[S_HELD] * sgn * ey
    # regressor: the force of a unit m*r, (w^2 cos + alpha sin, w^2 sin - alpha cos)
    c, s = math.cos(angle_k), math.sin(angle_k)
    g0 = w * w * c + st[S_ALPHA] * s
    g1 = w * w * s - st[S_ALPHA] * c
    if abs(w) * RPM_PER_RAD_S >= p[A_EST_RPM]:
        forget = math.exp(-dt / p[A_EST_TAU])
        st[S_SFG] = forget * st[S_SFG] + (f0 * g0 + f1 * g1) * dt
        st[S_SGG] = forget * st[S_SGG] + (g0 * g0 + g1 * g1) * dt
        st[S_REVS] += abs(angle_k - st[S_LAST_ANGLE]) / (2.0 * math.pi)
        if st[S_SGG] > 0:
            fit = max(0.0, st[S_SFG] / st[S_SGG])
            # within the first min_revs the fit has seen too little of a revolution to be trusted:
            # the prior (a light load) is a floor that a share of the fit may raise, so a heavy load
            # gets friction as soon as the fit shows it while a light one keeps the prior's
            st[S_MR] = fit if st[S_REVS] >= p[A_MIN_REVS] else max(p[A_PRIOR_MR], p[A_EARLY_WEIGHT] * fit)
    st[S_LAST_ANGLE] = angle_k


@njit(cache=True)
def _adaptive(p, mat, st, stamp_ns, lvdt, accel, angle, speed, k0, k1, out):
    for k in range(k0, k1):
        ns = float(stamp_ns[k])
        first = st[S_HAS_LAST] == 0.0
        ready = not first and ns > st[S_LAST_NS]
        dt = (ns - st[S_LAST_NS]) * 1e-9 if ready else 0.0
        tub_motion(st, p[A_BANDWIDTH], p[A_LEAK], stamp_ns, lvdt, accel, k, k + 1)
        if first:
            st[S_LAST_W], st[S_LAST_ANGLE], st[S_MR] = speed[k], angle[k], p[A_PRIOR_MR]
        elif ready:
            estimate_unbalance(p, st, dt, lvdt[k], accel[k], angle[k], speed[k], mat)
        # the estimate at the scan the drum enters the blend (the early-spin estimate, for the record):
        # taken per scan, not per call, so that it does not depend on the control rate
        if st[S_EARLY_SET] == 0.0 and abs(speed[k]) * RPM_PER_RAD_S >= p[A_SWITCH] - 0.5 * p[A_BLEND]:
            st[S_MR_EARLY], st[S_EARLY_SET] = st[S_MR], 1.0
    w = abs(speed[k1 - 1])
    rpm = w * RPM_PER_RAD_S
    # the force the friction follows stops growing at cap_rpm (past the resonances it only loads the cabinet);
    # the floor holds only where a whirling tub cannot be locked, the ceiling everywhere (adaptive.py says why)
    w_cap = min(w, p[A_CAP_RPM] / RPM_PER_RAD_S)
    follow = p[A_BETA] * st[S_MR] * w_cap * w_cap
    if rpm >= p[A_FLOOR_RPM]:
        follow = max(follow, p[A_FLOOR])
    level = blend(rpm, min(p[A_CEIL], follow), p[A_LOW], p[A_SWITCH], p[A_BLEND])
    st[S_CMD] = min(p[A_HI], max(p[A_LO], level))
    out[:] = level


@njit(cache=True)
def run_law(law, p, mat, st, stamp_ns, lvdt, accel, angle, speed, k0, k1, out):
    """Levels (N, NaN = passive) of the built-in law ``law`` after the scans ``k0 .. k1 - 1``."""
    if law == LAW_PASSIVE:
        out[:] = np.nan
        return
    if law == LAW_SKYHOOK_ONOFF:
        _onoff(p, st, stamp_ns, lvdt, accel, k0, k1, out)
        return
    if law == LAW_ADAPTIVE:
        _adaptive(p, mat, st, stamp_ns, lvdt, accel, angle, speed, k0, k1, out)
        return
    if law == LAW_SCHEDULED:
        rpm = abs(speed[k1 - 1]) * RPM_PER_RAD_S
        out[:] = blend(rpm, p[0], p[1], p[2], p[3])
        return
    tub_motion(st, p[0], p[1], stamp_ns, lvdt, accel, k0, k1)
    for d in range(out.shape[0]):
        ex, ey = mat[d, M_AXIS], mat[d, M_AXIS + 1]
        v_rel = ex * st[S_VREL] + ey * st[S_VREL + 1]
        v_abs = ex * st[S_VABS] + ey * st[S_VABS + 1]
        level = 0.0
        if law == LAW_SKYHOOK:
            # ideal force -c v_abs on the tub; the damper's is -level sgn(v_rel)
            if v_abs * v_rel > 0:
                level = p[2] * abs(v_abs)
        elif law == LAW_GROUNDHOOK:
            v_cab = v_abs - v_rel
            if v_cab * v_rel < 0:
                level = p[2] * abs(v_cab)
        elif law == LAW_LQR:
            u = 0.0
            for i in range(2):
                u -= mat[d, M_GAIN + i] * st[S_Q + i] + mat[d, M_GAIN + 2 + i] * st[S_VREL + i]
            if u * v_rel < 0:
                level = abs(u)
        out[d] = max(0.0, level)


@njit(cache=True)
def actuate(commands, state, lo, hi, tau, dt, held):
    """The semi-active dampers' range and lag (see :mod:`.semi_active_damper`): ``held`` gets the
    level to hold for the next ``dt`` (NaN where not commanded, whose state drops to ``lo``)."""
    decay = math.exp(-dt / tau) if tau > 0 else 0.0
    # mean over the chunk of target + (start - target) exp(-t / tau)
    mean_weight = tau / dt * (1.0 - decay) if tau > 0 else 0.0
    for d in range(commands.shape[0]):
        if math.isnan(commands[d]):
            state[d] = lo
            held[d] = np.nan
            continue
        target = min(hi, max(lo, commands[d]))
        start = state[d]
        held[d] = target + (start - target) * mean_weight
        state[d] = target + (start - target) * decay

