"""The one definition of the model's flat arrays: the state vector, the body parameters and
the parameter row of each element kind, and the DAQ's sensor parameters.

The kernels work on flat float arrays for speed; every other module (simulator, linearisation,
controllers, diagnosis effects, plugins) addresses them through these names, never by slot
number, so a field added here cannot silently shift what a plugin reads.  The constants are
plain ints and slices because numba compiles them into the kernels as literals.
"""
from __future__ import annotations

# ---- state vector ---------------------------------------------------------------------------
# CoM position (cabinet axes, m); orientation quaternion (w, x, y, z) body -> cabinet; CoM
# velocity (cabinet axes); angular velocity (BODY axes); work of the dampers and of the
# unbalance on the tub (J); the cabinet's displacement and velocity (zero on a rigid cabinet);
# the force states of elastic damper end mounts (zero unless a damper has a bushing stiffness).
POS = slice(0, 3)
QUAT = slice(3, 7)
QUAT_W = 3
QUAT_XYZW = [4, 5, 6, 3]           # the quaternion reordered (x, y, z, w), as ROS messages hold it
VEL = slice(7, 10)
OMEGA_BODY = slice(10, 13)
WORK_DAMPERS = 13
WORK_UNBALANCE = 14
CAB_DISP = slice(15, 18)
CAB_VEL = slice(18, 21)
MAX_BUSHINGS = 8
BUSH0 = 21
BUSHINGS = slice(BUSH0, BUSH0 + MAX_BUSHINGS)
STATE_SIZE = BUSH0 + MAX_BUSHINGS

# ---- body parameters ------------------------------------------------------------------------
# tub mass M, gravity g, drum polar inertia, unbalance mass m_u, radius r_u and axial place z_u,
# cabinet mass (0 = rigid) and its mount stiffness and damping (x, y, z each), the migration of
# the unbalance (rate of m*r as a fraction per s, rate of z_u in m/s)
B_MASS, B_G, B_JDRUM, B_MU, B_RU, B_ZU, B_CAB_MASS = 0, 1, 2, 3, 4, 5, 6
B_CAB_K, B_CAB_C = 7, 10           # first of three (x, y, z)
B_MIG_MR, B_MIG_Z = 13, 14
BODY_SIZE = 15

# ---- elements -------------------------------------------------------------------------------
SPRING, DAMPER, TIE = 0, 1, 2      # element kinds
ROW_SIZE = 8                       # width of every element's parameter row

# spring: tension = k s + k3 s^3 with s the stretch beyond the free length
SPRING_K, SPRING_FREE_LENGTH, SPRING_K3 = 0, 1, 2
# damper: Tustin C0..C3 (thesis eq. 2.22), sgn regularisation speed, 1 = clamped to dissipative,
# semi-active command level (< 0 = passive Tustin), end-mount bushing stiffness (0 = rigid)
DAMPER_C0, DAMPER_C1, DAMPER_C2, DAMPER_C3 = 0, 1, 2, 3
DAMPER_SIGN_REG, DAMPER_CLAMPED, DAMPER_COMMAND, DAMPER_BUSHING_K = 4, 5, 6, 7
PASSIVE = -1.0                     # DAMPER_COMMAND of the stock passive damper
# tie (a linear spring-damper in cabinet axes, e.g. a door gasket): stiffness x, y, z, damping x, y, z
TIE_K, TIE_C = 0, 3                # first of three

# ---- DAQ sensor parameters: the ``sp`` vector of sensors/scan_kernel.py ----------------------
# noise sigma and resolution of the loadcells, LVDTs and accelerometers, the drum encoder's
# angle resolution, the AC coupling's high-pass coefficient and whether it is on
SP_LC_NOISE, SP_LC_RES, SP_LVDT_NOISE, SP_LVDT_RES, SP_ACC_NOISE, SP_ACC_RES, SP_TACH_RES, SP_HP_A, \
    SP_HP_ON = range(9)
SP_SIZE = 9
