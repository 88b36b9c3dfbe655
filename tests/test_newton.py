"""The rest pose's root solver on systems with known roots, and where there is none."""
from __future__ import annotations

import numpy as np
import pytest

from hwm_sim.core.errors import CoreError
from hwm_sim.core.newton import NoConvergence, solve_root


def test_converges_to_rounding_on_a_nonlinear_system():
    # x^3 = 2 and x y = 1: the root is (2^(1/3), 2^(-1/3))
    root = solve_root(lambda v: np.array([v[0] ** 3 - 2.0, v[0] * v[1] - 1.0]), np.array([1.0, 1.0]))
    assert root.x == pytest.approx([2 ** (1 / 3), 2 ** (-1 / 3)], rel=4e-16, abs=0)
    assert np.abs(root.residual).max() < 1e-15


def test_a_root_at_the_start_stays_exactly_there():
    root = solve_root(lambda v: np.array([np.sinh(v[0]), v[1] + v[1] ** 3]), np.zeros(2))
    assert np.array_equal(root.x, np.zeros(2))


def test_no_root_is_an_error_naming_the_system():
    with pytest.raises(NoConvergence, match="toy system") as info:
        solve_root(lambda v: np.array([v[0] ** 2 + 1.0]), np.array([0.5]), what="toy system")
    assert isinstance(info.value, CoreError)
