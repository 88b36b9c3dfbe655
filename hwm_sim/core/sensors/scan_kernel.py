"""One DAQ scan of every rig sensor (thesis §3.1.2, §3.4), compiled.

* loadcell under each spring/damper cabinet attachment: the x-component of the element's
  force on the cabinet (+x pushes the cabinet down) minus its rest value (tared), i.e. the
  thesis's F_RSx, F_LSx, F_RDx, F_LD1x, F_LD2x, at 0.68 N resolution;
* LVDT pair on the tub's centre of mass: x and y displacement from rest relative to the
  cabinet (they sit on it), 1.5 um resolution;
* AC-coupled accelerometers on tub-fixed points: the kinematic acceleration of the point
  a + alpha x r + w x (w x r) in cabinet axes, times a per-sensor gain error (+-5 %, drawn once
  from the seed), through a first-order high-pass (no gravity, no DC, as the contract says),
  0.029 mm/s^2 resolution;
* drum encoder: unwrapped angle floored to the encoder count, speed in rad/s.

Every channel gets additive Gaussian noise and rounding to its resolution (0 = none); the
noise is drawn outside (NumPy's generators, one stream per sensor type, always drawn even
with sigma = 0 so no channel's stream depends on another's settings) and passed in per scan.

:class:`~hwm_sim.core.sensors.daq.RigSensorModel` loops :func:`scan` over a chunk and the
compiled closed loop (:mod:`hwm_sim.core.control.loop_kernel`) calls it once per scan, so both
get the same numbers from the same code.  The operations keep the order of the vectorised
NumPy model this replaced (cross products, then gain, the high-pass's direct form II
transposed step, noise, round-half-even), so ``hwm simulate`` bags did not change by a bit.
"""
from __future__ import annotations

import numpy as np

from hwm_sim.core.jit import njit
from hwm_sim.core.layout import (
    SP_ACC_NOISE,
    SP_ACC_RES,
    SP_HP_A,
    SP_HP_ON,
    SP_LC_NOISE,
    SP_LC_RES,
    SP_LVDT_NOISE,
    SP_LVDT_RES,
    SP_TACH_RES,
)


@njit(cache=True, inline="always", error_model="numpy")
def _measure(value, noise_sigma, noise, resolution):
    noisy = value + noise_sigma * noise
    return np.rint(noisy / resolution) * resolution if resolution > 0 else noisy


# inlined where it is called, as the force balance is: passing its 26 arguments cost more than the
# scan itself (a 15 s run's scans 4.7 -> 1.2 ms, bench/bench_physics.py --baseline)
@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def scan(force, lc_idx, rest_fx, pos, cab_disp, rest_pos, acc, alpha, omega, qx, qy, qz, qw, angle, speed,
         points, gains, sp, hp_zi, hp_started, n_lc, n_lvdt, n_acc, out_lc, out_lvdt, out_acc):
    """Readings of one scan into ``out_lc`` (L,), ``out_lvdt`` (2,), ``out_acc`` (P, 3); returns the
    (drum angle, speed) the tachometer reports.

    ``force`` (E, 3) element forces on the cabinet, ``pos``/``cab_disp``/``acc``/``alpha``/``omega``
    (3,) truth, the orientation as quaternion components; ``hp_zi`` (P, 3) and ``hp_started``
    (1,) are the high-pass state, carried between calls; ``n_*`` this scan's standard normals.
    """
    for i in range(lc_idx.shape[0]):
        out_lc[i] = _measure(force[lc_idx[i], 0] - rest_fx[i], sp[SP_LC_NOISE], n_lc[i], sp[SP_LC_RES])
    for i in range(2):
        # the LVDTs sit on the cabinet: they see the tub relative to it
        out_lvdt[i] = _measure((pos[i] - cab_disp[i]) - rest_pos[i], sp[SP_LVDT_NOISE], n_lvdt[i], sp[SP_LVDT_RES])
    x, y, z, w = qx, qy, qz, qw
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    a = sp[SP_HP_A]
    for p in range(points.shape[0]):
        b0, b1, b2 = points[p, 0], points[p, 1], points[p, 2]
        rx = r00 * b0 + r01 * b1 + r02 * b2
        ry = r10 * b0 + r11 * b1 + r12 * b2
        rz = r20 * b0 + r21 * b1 + r22 * b2
        # w x (w x r)
        cx = omega[1] * rz - omega[2] * ry
        cy = omega[2] * rx - omega[0] * rz
        cz = omega[0] * ry - omega[1] * rx
        pa0 = acc[0] + (alpha[1] * rz - alpha[2] * ry) + (omega[1] * cz - omega[2] * cy)
        pa1 = acc[1] + (alpha[2] * rx - alpha[0] * rz) + (omega[2] * cx - omega[0] * cz)
        pa2 = acc[2] + (alpha[0] * ry - alpha[1] * rx) + (omega[0] * cy - omega[1] * cx)
        for i, v in ((0, pa0), (1, pa1), (2, pa2)):
            v = v * gains[p]
            if sp[SP_HP_ON] > 0:
                if hp_started[0] == 0.0:
                    hp_zi[p, i] = -a * v     # settled on the first input: no start-up transient
                out = a * v + hp_zi[p, i]
                hp_zi[p, i] = -a * v - -a * out
                v = out
            out_acc[p, i] = _measure(v, sp[SP_ACC_NOISE], n_acc[p, i], sp[SP_ACC_RES])
    hp_started[0] = 1.0
    res = sp[SP_TACH_RES]
    return (np.floor(angle / res) * res if res > 0 else angle), speed


@njit(cache=True, nogil=True, error_model="numpy")
def scan_chunk(pick, force, lc_idx, rest_fx, pos, cab_disp, rest_pos, acc, alpha, omega, quat_xyzw, angle,
               speed, points, gains, sp, hp_zi, hp_started, n_lc, n_lvdt, n_acc, out_lc, out_lvdt, out_acc,
               out_angle, out_speed):
    """:func:`scan` of truth rows ``pick`` into output rows 0, 1, ... (the offline and bridge path)."""
    for k in range(pick.shape[0]):
        j = pick[k]
        out_angle[k], out_speed[k] = scan(
            force[j], lc_idx, rest_fx, pos[j], cab_disp[j], rest_pos, acc[j], alpha[j], omega[j],
            quat_xyzw[j, 0], quat_xyzw[j, 1], quat_xyzw[j, 2], quat_xyzw[j, 3], angle[j], speed[j], points, gains,
            sp, hp_zi, hp_started, n_lc[k], n_lvdt[k], n_acc[k], out_lc[k], out_lvdt[k], out_acc[k])
