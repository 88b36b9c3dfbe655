"""Vectorised quaternion -> rotation matrix (body -> cabinet) for post-processing arrays."""
from __future__ import annotations

import numpy as np


def matrices_xyzw(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices from (N, 4) unit quaternions in ROS order (x, y, z, w)."""
    x, y, z, w = np.asarray(q, float).T
    R = np.empty((*np.shape(x), 3, 3))     # filled in place: no stacked rows copied again
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R
