"""The one joint-limit type: the UR5e's values, both arms side by side, scaled rates."""

import numpy as np
import pytest

from robots import ur5e
from robots.errors import RobotsError
from robots.joint_limits import JointLimits


def test_ur5e_limits_are_the_arm_constants():
    limits = JointLimits.ur5e()
    assert limits.n_joints == 6
    np.testing.assert_array_equal(limits.q_min, ur5e.Q_MIN)
    np.testing.assert_array_equal(limits.qddd_max, ur5e.QDDD_MAX)


def test_pair_tiles_left_then_right_and_scales_only_the_rates():
    pair = JointLimits.ur5e_pair(0.5)
    assert pair.n_joints == 12
    np.testing.assert_array_equal(pair.q_max, np.tile(ur5e.Q_MAX, 2))
    np.testing.assert_array_equal(pair.qd_max, np.tile(ur5e.QD_MAX, 2) * 0.5)
    np.testing.assert_array_equal(pair.qdd_max, np.tile(ur5e.QDD_MAX, 2) * 0.5)
    np.testing.assert_array_equal(pair.qddd_max, np.tile(ur5e.QDDD_MAX, 2) * 0.5)


def test_limits_do_not_change_under_their_users():
    source = ur5e.QD_MAX.copy()
    limits = JointLimits(ur5e.Q_MIN, ur5e.Q_MAX, source, ur5e.QDD_MAX, ur5e.QDDD_MAX)
    source[0] = 99.0  # the caller's array is copied
    assert limits.qd_max[0] == ur5e.QD_MAX[0]
    with pytest.raises(ValueError):
        limits.qd_max[0] = 0.0


@pytest.mark.parametrize("scale", [0.0, -0.5, 1.5])
def test_scale_outside_0_1_is_refused(scale):
    with pytest.raises(RobotsError, match=r"\(0, 1\]"):
        JointLimits.ur5e().scaled(scale)


def test_inconsistent_limits_are_refused():
    lo, hi, v, a, j = ur5e.Q_MIN, ur5e.Q_MAX, ur5e.QD_MAX, ur5e.QDD_MAX, ur5e.QDDD_MAX
    with pytest.raises(RobotsError, match="shapes"):
        JointLimits(lo, hi, v[:5], a, j)
    with pytest.raises(RobotsError, match="q_min <= q_max"):
        JointLimits(hi, lo, v, a, j)
    with pytest.raises(RobotsError, match="positive"):
        JointLimits(lo, hi, v, -a, j)
