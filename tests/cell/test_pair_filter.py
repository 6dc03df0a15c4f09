"""Pairs that would close on air are dropped before planning."""

from __future__ import annotations

import numpy as np

from cell.pair_filter import pairs_on_object, points_between_fingers
from grasping.grasp import BimanualGrasp, Grasp
from tests.cell.scripted_plan import BAR, bar_pair


def _bar_cloud(n: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.uniform(-0.5, 0.5, (n, 3)) * np.array(BAR) + np.array([0.0, 0.0, BAR[2] / 2])


def test_grasps_on_the_bar_keep_points_between_the_pads():
    cloud = _bar_cloud()
    pair = bar_pair()
    counts = points_between_fingers(np.array([pair.first.pose, pair.second.pose]), np.array([0.06, 0.06]), cloud)
    assert np.all(counts > 50)
    off = pair.first.pose.copy()
    off[0, 3] += 0.12  # 12 cm to the side of the bar: air between the pads
    assert points_between_fingers(off[None], np.array([0.06]), cloud)[0] == 0


def test_pairs_on_air_are_dropped_and_order_is_kept():
    cloud = _bar_cloud()
    good = bar_pair()
    shifted = good.first.pose.copy()
    shifted[2, 3] += 0.3  # 30 cm above the bar
    half_bad = BimanualGrasp(Grasp(shifted, 0.06), good.second, 0.95)
    second_good = BimanualGrasp(good.second, good.first, 0.5)
    kept = pairs_on_object([half_bad, good, second_good], cloud)
    assert kept == [good, second_good]
    assert pairs_on_object([half_bad], cloud, min_points=0) == [half_bad]
