"""DA2 bimanual metrics: force closure, dexterity, torque balance, combined score."""

import numpy as np
import pytest

from grasping.errors import GraspingError
from grasping.quality import (
    _dexterity_raw,
    _reference,
    _spread,
    antipodal,
    bimanual_quality,
    dexterity,
    force_closure,
    grasp_matrix,
    torque_balance,
)

# A 0.6 x 0.4 x 0.3 m box centred at the origin; grasp k squeezes the x faces at y = +-0.1.
BOX_CONTACTS = np.array([[[-0.3, 0.1, 0.0], [0.3, 0.1, 0.0], [-0.3, -0.1, 0.0], [0.3, -0.1, 0.0]]])
BOX_NORMALS = np.array([[[-1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]]])
COM = np.zeros(3)


def test_two_antipodal_grasps_on_opposite_faces_are_in_force_closure():
    fc = force_closure(BOX_CONTACTS, BOX_NORMALS, COM)
    assert fc[0] > 0.1
    # a perpendicular second grasp (through the y faces) is as good or better
    cross = BOX_CONTACTS.copy()
    cross[0, 2:] = [[0.0, -0.2, 0.0], [0.0, 0.2, 0.0]]
    normals = BOX_NORMALS.copy()
    normals[0, 2:] = [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
    assert force_closure(cross, normals, COM)[0] >= fc[0]


def test_four_contacts_on_one_line_are_not_in_force_closure():
    line = np.array([[[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]]])
    assert force_closure(line, BOX_NORMALS, COM)[0] == 0.0
    assert dexterity(line, COM)[0] == pytest.approx(0.0, abs=1e-6)
    # moving one grasp off the line restores force closure
    off = line.copy()
    off[0, 2:, 2] = 0.1
    assert force_closure(off, BOX_NORMALS, COM)[0] > 0.0


def test_a_normal_outside_the_friction_cone_breaks_force_closure():
    tilted = BOX_NORMALS.copy()
    angle = np.arctan(0.5) + 0.1  # just outside the mu = 0.5 cone
    tilted[0, 1] = [np.cos(angle), np.sin(angle), 0.0]
    assert not antipodal(BOX_CONTACTS, tilted, friction=0.5)[0]
    assert force_closure(BOX_CONTACTS, tilted, COM, friction=0.5)[0] == 0.0
    # with more friction the same contact is inside the cone again
    assert force_closure(BOX_CONTACTS, tilted, COM, friction=1.0)[0] > 0.0


def test_torque_balance_is_best_for_a_pair_symmetric_about_the_com():
    offsets = np.array([0.0, 0.05, 0.1, 0.2])
    contacts = np.repeat(BOX_CONTACTS, len(offsets), axis=0)
    # grasp 2 moves away from grasp 1 along y: the pair's midpoint leaves the com
    contacts[:, 2:, 1] -= offsets[:, None]
    torque = torque_balance(contacts, COM)
    assert torque[0] == pytest.approx(1.0)
    assert np.all(np.diff(torque) < 0)
    # gravity along the line between the grasps: nothing to balance once symmetric
    assert torque_balance(BOX_CONTACTS, COM, gravity=(0, 0, -1))[0] == pytest.approx(1.0)
    # com off to the side of one grasp: that gripper carries everything
    assert torque_balance(BOX_CONTACTS, np.array([0.0, 0.1, 0.0]))[0] == pytest.approx(0.0)


def test_metrics_are_in_unit_range_and_batched_equals_single():
    rng = np.random.default_rng(0)
    contacts = rng.uniform(-0.4, 0.4, (64, 4, 3))
    # roughly antipodal contacts so that some pairs pass
    contacts[:, 1] = contacts[:, 0] + rng.uniform(0.02, 0.12, (64, 1)) * np.array([1.0, 0, 0])
    contacts[:, 3] = contacts[:, 2] + rng.uniform(0.02, 0.12, (64, 1)) * np.array([0, 1.0, 0])
    normals = np.zeros_like(contacts)
    normals[:, 0], normals[:, 1], normals[:, 2], normals[:, 3] = [-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]
    normals += rng.normal(0, 0.2, normals.shape)
    q = bimanual_quality(contacts, normals, COM)
    for values in q:
        assert np.all((values >= 0) & (values <= 1))
    assert 0 < np.count_nonzero(q.force_closure) < 64
    assert np.allclose(q.quality, 0.5 * q.force_closure + 0.4 * q.dexterity + 0.1 * q.torque)
    single = [bimanual_quality(contacts[[k]], normals[[k]], COM).quality[0] for k in range(0, 64, 9)]
    assert np.allclose(single, q.quality[::9])


def test_force_closure_does_not_depend_on_the_frame():
    rng = np.random.default_rng(1)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R *= np.sign(np.linalg.det(R))
    t = np.array([0.3, -0.2, 1.0])
    moved = BOX_CONTACTS @ R.T + t
    assert force_closure(moved, BOX_NORMALS @ R.T, t)[0] == pytest.approx(
        force_closure(BOX_CONTACTS, BOX_NORMALS, COM)[0], rel=0.05
    )
    assert dexterity(moved, t)[0] == pytest.approx(dexterity(BOX_CONTACTS, COM)[0])


def test_bad_shapes_raise():
    with pytest.raises(GraspingError):
        force_closure(np.zeros((2, 3, 3)), np.ones((2, 3, 3)), COM)
    with pytest.raises(GraspingError):
        force_closure(BOX_CONTACTS, np.zeros_like(BOX_NORMALS), COM)


def test_dexterity_is_the_grasp_matrix_isotropy_relative_to_the_reference_pair():
    rng = np.random.default_rng(4)
    contacts = rng.uniform(-0.3, 0.3, (10, 4, 3))
    contacts[:, 1] = contacts[:, 0] + rng.uniform(-0.05, 0.05, (10, 3))  # gripper-like pairs
    contacts[:, 3] = contacts[:, 2] + rng.uniform(-0.05, 0.05, (10, 3))
    centroid = contacts.mean(axis=1)
    scale = np.full(10, 0.5)
    expected = []
    for k in range(10):
        sigma = np.linalg.svd(grasp_matrix(contacts[[k]], centroid[k], scale[[k]])[0], compute_uv=False)
        expected.append(sigma.min() / sigma.max())
    raw = _dexterity_raw(_spread(contacts, scale)[0])
    assert np.allclose(raw, expected)
    reference = _reference(0.5, scale)[1]
    assert np.allclose(dexterity(contacts, COM, torque_scale=0.5), np.minimum(1.0, raw / reference))
    assert dexterity(contacts, COM, torque_scale=0.5).min() < 1.0
