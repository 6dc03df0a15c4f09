"""Shadow depth: how far behind the observed surface a point lies, as the camera that sees it
best has it."""

from __future__ import annotations

import numpy as np
import pytest

from grasping.visibility import RAY_RADIUS, SURFACE_SLACK, shadow_depth


@pytest.fixture(scope="module")
def wall() -> np.ndarray:
    """A wall's observed face: points 5 mm apart on x = 0, |y| and |z| up to 0.2 m."""
    y, z = np.meshgrid(np.arange(-0.2, 0.2001, 0.005), np.arange(-0.2, 0.2001, 0.005))
    return np.column_stack([np.zeros(y.size), y.ravel(), z.ravel()])


IN_FRONT = np.array([-1.0, 0.0, 0.0])  # a camera facing the wall's observed face
BEHIND = np.array([1.0, 0.0, 0.0])  # one on the other side


def test_a_point_behind_the_wall_is_as_deep_as_it_lies_behind_it(wall):
    queries = np.array([[0.05, 0.0, 0.0], [0.12, 0.05, -0.03], [-0.05, 0.0, 0.0], [0.05, 0.5, 0.0]])
    depth = shadow_depth(wall, IN_FRONT[None], queries)
    # Behind: its range minus the wall's on the same ray (the ray to a point off-axis is slanted).
    expected = np.linalg.norm(queries[:2] - IN_FRONT, axis=1) - np.array(
        [1.0, np.linalg.norm([1.0, 0.05 / 1.12, 0.03 / 1.12])]
    )
    np.testing.assert_allclose(depth[:2], expected, atol=0.002)
    assert depth[2] == 0.0  # in front of the wall: seen empty
    assert depth[3] == 0.0  # beside it: no point on its ray


def test_a_point_on_the_surface_or_seen_by_another_camera_is_not_hidden(wall):
    on_surface = np.array([[SURFACE_SLACK / 2, 0.0, 0.0]])
    assert shadow_depth(wall, IN_FRONT[None], on_surface)[0] == 0.0
    behind = np.array([[0.05, 0.0, 0.0]])
    assert shadow_depth(wall, IN_FRONT[None], behind)[0] > 0.04
    assert shadow_depth(wall, np.stack([IN_FRONT, BEHIND]), behind)[0] == 0.0  # the other camera sees it
    assert shadow_depth(wall, np.zeros((0, 3)), behind)[0] == np.inf  # no camera: unknown


def test_a_gap_in_the_cloud_wider_than_the_ray_lets_the_camera_see_through(wall):
    holed = wall[np.linalg.norm(wall[:, 1:], axis=1) > 3 * RAY_RADIUS]
    behind = np.array([[0.05, 0.0, 0.0]])
    assert shadow_depth(holed, IN_FRONT[None], behind)[0] == 0.0
    assert shadow_depth(wall, IN_FRONT[None], behind)[0] > 0.04
