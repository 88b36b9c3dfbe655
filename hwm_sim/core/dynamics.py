"""Equations of motion of the suspended tub: nonlinear rigid-body Newton-Euler (thesis eq. 2.16).

State vector (``STATE_SIZE`` floats; every field is named in :mod:`hwm_sim.core.layout`):
CoM position p (3, cabinet axes, m), orientation
quaternion q = (w, x, y, z) body -> cabinet, CoM velocity v (3, cabinet axes), angular
velocity w_b (3, BODY axes), two work accumulators (J): work of the dampers and of
the unbalance on the tub, integrated with the motion so the energy balance is exact to
the integrator's order; then the cabinet's displacement and velocity (3 + 3), which stay
zero for the rigid cabinet of the thesis and move when the cabinet is given a mass and
mount stiffness (a frame or floor that is not rigid).  Element cabinet points move with it.
Last, ``MAX_BUSHINGS`` force states of elastic damper end mounts: a damper row with a
bushing stiffness (``rows[e, DAMPER_BUSHING_K]`` > 0) carries its force as a state instead of
evaluating its law instantly (see :func:`derivatives`); they stay zero otherwise.

The planar reductions (thesis Model 2: x, y, rotation about z; Model 3: x, y) are the same
equations with the other accelerations held at zero by ``dof_mask``: element code, unbalance
and integrator are shared, and on a planar run Model 2 equals Model 1 to rounding.

Elements (springs, dampers, ties) are rows of arrays so that any layout, free damper
positions or extra attachments run through one loop; see :mod:`hwm_sim.core.damper_law` and
:mod:`hwm_sim.core.spring_law` for the laws.
"""
from __future__ import annotations

import math

from hwm_sim.core.damper_law import damper_force
from hwm_sim.core.jit import njit
from hwm_sim.core.layout import (
    B_CAB_C,
    B_CAB_K,
    B_CAB_MASS,
    B_G,
    B_JDRUM,
    B_MASS,
    B_MIG_MR,
    B_MIG_Z,
    B_MU,
    B_RU,
    B_ZU,
    BUSH0,
    DAMPER_BUSHING_K,
    MAX_BUSHINGS,
    SPRING,
    STATE_SIZE,
    TIE,
    TIE_C,
    TIE_K,
    WORK_DAMPERS,
    WORK_UNBALANCE,
)
from hwm_sim.core.spring_law import spring_tension

# sliding level below which a bushing's force is not divided: keeps the Dahl rate finite where
# the clamped Tustin law gives ~0 N at low piston speed
BUSHING_FLOOR_N = 5.0


@njit(cache=True, inline="always", error_model="numpy")
def quat_to_matrix(w, x, y, z):
    """Rotation body -> cabinet as nine scalars (row-major): no array allocated in the hot loop."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


# inlined into each of the integrator's four stages: a call passes 17 arguments, ~10 % of a replay
@njit(cache=True, inline="always", error_model="numpy")
def derivatives(y, theta, dtheta, ddtheta, t, body, inertia, inertia_inv, kind, tub_pts, cab_pts, rows,
                rest_force, dof_mask, dy, element_force, accel):
    """dy/dt at state ``y`` and time ``t`` (drum angle, speed and acceleration at ``t`` given);
    also fills the force of each element ON THE CABINET and the
    CoM linear / angular (cabinet axes) acceleration ``accel`` (6,)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_matrix(y[3], y[4], y[5], y[6])
    px, py, pz = y[0], y[1], y[2]
    vx, vy, vz = y[7], y[8], y[9]
    wb0, wb1, wb2 = y[10], y[11], y[12]
    # angular velocity in cabinet axes
    ww0 = r00 * wb0 + r01 * wb1 + r02 * wb2
    ww1 = r10 * wb0 + r11 * wb1 + r12 * wb2
    ww2 = r20 * wb0 + r21 * wb1 + r22 * wb2

    cux, cuy, cuz = y[15], y[16], y[17]
    cvx, cvy, cvz = y[18], y[19], y[20]
    cfx, cfy, cfz = 0.0, 0.0, 0.0                   # dynamic load of the elements on the cabinet
    mass = body[B_MASS]
    fx, fy, fz = mass * body[B_G], 0.0, 0.0        # gravity along +x (x points down)
    mx, my, mz = 0.0, 0.0, 0.0                      # moment about the CoM, cabinet axes
    p_damp = 0.0
    n_bush = 0
    for m in range(BUSH0, STATE_SIZE):
        dy[m] = 0.0
    for e in range(kind.shape[0]):
        bx, by, bz = tub_pts[e, 0], tub_pts[e, 1], tub_pts[e, 2]
        rx = r00 * bx + r01 * by + r02 * bz
        ry = r10 * bx + r11 * by + r12 * bz
        rz = r20 * bx + r21 * by + r22 * bz
        # velocity of the tub point relative to the cabinet
        ux = vx + ww1 * rz - ww2 * ry - cvx
        uy = vy + ww2 * rx - ww0 * rz - cvy
        uz = vz + ww0 * ry - ww1 * rx - cvz
        dx = px + rx - cab_pts[e, 0] - cux
        dyy = py + ry - cab_pts[e, 1] - cuy
        dz = pz + rz - cab_pts[e, 2] - cuz
        k = kind[e]
        if k == TIE:
            gx = -rows[e, TIE_K] * dx - rows[e, TIE_C] * ux
            gy = -rows[e, TIE_K + 1] * dyy - rows[e, TIE_C + 1] * uy
            gz = -rows[e, TIE_K + 2] * dz - rows[e, TIE_C + 2] * uz
            p_damp -= rows[e, TIE_C] * ux * ux + rows[e, TIE_C + 1] * uy * uy + rows[e, TIE_C + 2] * uz * uz
        else:
            length = math.sqrt(dx * dx + dyy * dyy + dz * dz)
            ex, ey, ez = dx / length, dyy / length, dz / length
            if k == SPRING:
                f = spring_tension(length, rows[e])
            else:
                rate = ex * ux + ey * uy + ez * uz
                kb = rows[e, DAMPER_BUSHING_K]
                if kb > 0.0 and n_bush < MAX_BUSHINGS:
                    # elastic end mounts in series with the friction damper (Dahl's form): the
                    # force builds at kb * rate and saturates at the law's sliding level
                    f = y[BUSH0 + n_bush]
                    level = max(abs(damper_force(rate, rows[e])), BUSHING_FLOOR_N)
                    dy[BUSH0 + n_bush] = kb * (rate - abs(rate) * f / level)
                    n_bush += 1
                else:
                    f = damper_force(rate, rows[e])
                p_damp -= f * rate
            gx, gy, gz = -f * ex, -f * ey, -f * ez
        element_force[e, 0] = -gx
        element_force[e, 1] = -gy
        element_force[e, 2] = -gz
        cfx -= gx + rest_force[e, 0]
        cfy -= gy + rest_force[e, 1]
        cfz -= gz + rest_force[e, 2]
        fx += gx
        fy += gy
        fz += gz
        mx += ry * gz - rz * gy
        my += rz * gx - rx * gz
        mz += rx * gy - ry * gx

    # rotating unbalance: inertia force in body axes, thesis eq. (2.53) terms.  A migrating
    # unbalance (laundry redistributing during the run) drifts linearly in m*r and z_u from the
    # stated values at t = 0; the drift's own inertia terms (2 d(m r)/dt omega, ~1e-3 of
    # m r omega^2 for drifts of tens of percent over seconds) are left out.
    mr = body[B_MU] * body[B_RU] * max(0.0, 1.0 + body[B_MIG_MR] * t)
    ru, zu = body[B_RU], body[B_ZU] + body[B_MIG_Z] * t
    c, s = math.cos(theta), math.sin(theta)
    ub0 = mr * (dtheta * dtheta * c + ddtheta * s)
    ub1 = mr * (dtheta * dtheta * s - ddtheta * c)
    qb0, qb1, qb2 = ru * c, ru * s, zu
    gx = r00 * ub0 + r01 * ub1
    gy = r10 * ub0 + r11 * ub1
    gz = r20 * ub0 + r21 * ub1
    rx = r00 * qb0 + r01 * qb1 + r02 * qb2
    ry = r10 * qb0 + r11 * qb1 + r12 * qb2
    rz = r20 * qb0 + r21 * qb1 + r22 * qb2
    fx += gx
    fy += gy
    fz += gz
    mx += ry * gz - rz * gy
    my += rz * gx - rx * gz
    mz += rx * gy - ry * gx
    p_unb = (gx * (vx + ww1 * rz - ww2 * ry) + gy * (vy + ww2 * rx - ww0 * rz)
             + gz * (vz + ww0 * ry - ww1 * rx))

    # Euler's equation in body axes: I dw/dt = M - w x (I w + h_drum) - dh_drum/dt
    mb0 = r00 * mx + r10 * my + r20 * mz
    mb1 = r01 * mx + r11 * my + r21 * mz
    mb2 = r02 * mx + r12 * my + r22 * mz
    h0 = inertia[0, 0] * wb0 + inertia[0, 1] * wb1 + inertia[0, 2] * wb2
    h1 = inertia[1, 0] * wb0 + inertia[1, 1] * wb1 + inertia[1, 2] * wb2
    h2 = inertia[2, 0] * wb0 + inertia[2, 1] * wb1 + inertia[2, 2] * wb2 + body[B_JDRUM] * dtheta
    mb0 -= wb1 * h2 - wb2 * h1
    mb1 -= wb2 * h0 - wb0 * h2
    mb2 -= wb0 * h1 - wb1 * h0 + body[B_JDRUM] * ddtheta
    a0 = (inertia_inv[0, 0] * mb0 + inertia_inv[0, 1] * mb1 + inertia_inv[0, 2] * mb2) * dof_mask[3]
    a1 = (inertia_inv[1, 0] * mb0 + inertia_inv[1, 1] * mb1 + inertia_inv[1, 2] * mb2) * dof_mask[4]
    a2 = (inertia_inv[2, 0] * mb0 + inertia_inv[2, 1] * mb1 + inertia_inv[2, 2] * mb2) * dof_mask[5]

    dy[0], dy[1], dy[2] = vx, vy, vz
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    dy[3] = 0.5 * (-qx * wb0 - qy * wb1 - qz * wb2)
    dy[4] = 0.5 * (qw * wb0 + qy * wb2 - qz * wb1)
    dy[5] = 0.5 * (qw * wb1 + qz * wb0 - qx * wb2)
    dy[6] = 0.5 * (qw * wb2 + qx * wb1 - qy * wb0)
    dy[7] = fx / mass * dof_mask[0]
    dy[8] = fy / mass * dof_mask[1]
    dy[9] = fz / mass * dof_mask[2]
    dy[10], dy[11], dy[12] = a0, a1, a2
    dy[WORK_DAMPERS] = p_damp
    dy[WORK_UNBALANCE] = p_unb
    # cabinet on its mounts; the mounts' preload carries the static element loads
    dy[15], dy[16], dy[17] = cvx, cvy, cvz
    mc = body[B_CAB_MASS]
    if mc > 0.0:
        dy[18] = (cfx - body[B_CAB_K] * cux - body[B_CAB_C] * cvx) / mc
        dy[19] = (cfy - body[B_CAB_K + 1] * cuy - body[B_CAB_C + 1] * cvy) / mc
        dy[20] = (cfz - body[B_CAB_K + 2] * cuz - body[B_CAB_C + 2] * cvz) / mc
    else:
        dy[18], dy[19], dy[20] = 0.0, 0.0, 0.0
    accel[0], accel[1], accel[2] = dy[7], dy[8], dy[9]
    accel[3] = r00 * a0 + r01 * a1 + r02 * a2
    accel[4] = r10 * a0 + r11 * a1 + r12 * a2
    accel[5] = r20 * a0 + r21 * a1 + r22 * a2
