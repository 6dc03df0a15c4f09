"""Simulated Azure Kinect: ideal geometry, noise model, invalid pixels, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import open3d as o3d
import pytest
import trimesh

from perception.frame import Frame
from robots.cell_config import load_cell_config
from sim_cell.errors import SceneError
from sim_cell.kinect import SimulatedKinect, build_scene, frame_points, render_object_views, table_mesh
from sim_cell.kinect_noise import KinectNoiseModel
from sim_cell.objects import make_object
from sim_cell.placement import random_table_pose

CONFIG = load_cell_config()
CAMERA = CONFIG.cameras[0]


def _wall(depth: float, tilt: float = 0.0) -> trimesh.Trimesh:
    """A 6 m square slab whose front face crosses the optical axis at `depth` [m], tilted `tilt` [rad] about camera x."""
    T_camera_wall = trimesh.transformations.rotation_matrix(tilt, [1, 0, 0])
    T_camera_wall[:3, 3] = (0.0, 0.0, depth)
    slab = trimesh.creation.box([6.0, 6.0, 0.02], transform=trimesh.transformations.translation_matrix([0, 0, 0.01]))
    return slab.apply_transform(CAMERA.T_world_camera @ T_camera_wall)


@pytest.fixture(scope="module")
def scene_views() -> tuple:
    obj = make_object("chair", 3)
    T = random_table_pose(obj, np.random.default_rng(0), CONFIG)
    # no floor: pixels with no surface behind them must read 0 in both
    ideal = render_object_views(obj, T, CONFIG, np.random.default_rng(1), noise=False, floor=False)
    noisy = render_object_views(obj, T, CONFIG, np.random.default_rng(1), noise=True, floor=False)
    return obj, T, ideal, noisy


def test_frames_carry_the_camera_model(scene_views: tuple) -> None:
    _, _, ideal, noisy = scene_views
    assert [f.camera_name for f in noisy] == [c.name for c in CONFIG.cameras]
    for frame, camera in zip(noisy, CONFIG.cameras):
        assert isinstance(frame, Frame) and frame.depth.shape == (camera.height, camera.width)
        assert frame.depth.dtype == np.float32
        np.testing.assert_allclose(frame.intrinsics.K, camera.K)
        np.testing.assert_allclose(frame.T_world_camera, camera.T_world_camera)


def test_ideal_depth_back_projects_onto_the_true_surface(scene_views: tuple) -> None:
    obj, T, ideal, _ = scene_views
    meshes = [obj.mesh_in_world(T), *table_mesh(CONFIG, floor=False)]
    scene = build_scene(meshes)
    for frame in ideal:
        points = frame_points(frame)
        distance = scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
        assert len(points) > 10000
        assert distance.max() < 5e-4  # sub-millimetre


def test_object_is_seen_by_both_cameras(scene_views: tuple) -> None:
    obj, T, ideal, noisy = scene_views
    top = obj.mesh_in_world(T).bounds[1, 2]
    for frame in (*ideal, *noisy):
        points = frame_points(frame)
        above = points[(points[:, 2] > 0.02) & (points[:, 2] < top + 0.02)]
        assert len(above) > 2000


def test_noisy_depth_is_valid_or_zero_and_close_to_the_truth(scene_views: tuple) -> None:
    _, _, ideal, noisy = scene_views
    model = KinectNoiseModel()
    for clean, frame in zip(ideal, noisy):
        valid = frame.depth > 0
        d = frame.depth[valid]
        assert d.min() >= CAMERA.depth_range[0] and d.max() <= CAMERA.depth_range[1]
        assert np.all(clean.depth[valid] > 0)  # nothing read where nothing is
        error = d - clean.depth[valid]
        assert np.abs(error).max() < 0.2  # no wild points
        assert 0 < np.median(np.abs(error)) < 0.01
        assert 0.5 < valid.sum() / (clean.depth > 0).sum() < 1.0  # some pixels lost, most kept
        # quantised to 1 mm
        np.testing.assert_allclose(d * 1000, np.round(d * 1000), atol=2e-3)
        assert model.quantisation == 0.001


def test_depth_discontinuities_read_invalid(scene_views: tuple) -> None:
    _, _, ideal, noisy = scene_views
    for clean, frame in zip(ideal, noisy):
        z = clean.depth
        jump = (z[:, 1:] > 0) & (z[:, :-1] > 0) & (np.abs(z[:, 1:] - z[:, :-1]) > 0.1)
        assert jump.sum() > 50
        v, u = np.nonzero(jump)
        assert np.all(frame.depth[v, u] == 0) and np.all(frame.depth[v, u + 1] == 0)


def test_random_error_grows_with_distance_as_documented() -> None:
    model = KinectNoiseModel()
    assert model.random_std(0.5) == pytest.approx(0.0015)
    assert model.random_std(3.86) == pytest.approx(0.017)
    assert np.all(np.diff(model.random_std(np.linspace(0.5, 3.86, 20))) > 0)
    random_only = dataclasses.replace(model, offset_max=0.0, field_max=0.0, scale_max=0.0)
    kinect = SimulatedKinect(CAMERA, noise=True, noise_model=random_only)
    ideal_kinect = SimulatedKinect(CAMERA, noise=False)
    rng = np.random.default_rng(0)
    stds = []
    for depth in (1.0, 2.5):
        scene = build_scene([_wall(depth)])
        truth = ideal_kinect.capture_scene(scene, rng).depth[238:338, 270:370]
        measured = kinect.capture_scene(scene, rng).depth[238:338, 270:370]
        assert np.all(measured > 0)
        std = float(np.std(measured - truth))
        ray = np.sqrt(1 + ((np.arange(270, 370) - CAMERA.cx) / CAMERA.fx) ** 2)  # ~1 near the centre
        assert std == pytest.approx(model.random_std(depth * ray.mean()), rel=0.15)
        stds.append(std)
    assert stds[1] > 2.5 * stds[0]


def test_systematic_error_stays_within_the_specification() -> None:
    model = KinectNoiseModel()
    rng = np.random.default_rng(0)
    distance = np.full((576, 640), 2.0)
    distance[:, 320:] = 3.5
    biases = [model.systematic_bias(distance, rng) for _ in range(20)]
    for bias in biases:
        assert np.all(np.abs(bias) < 0.011 + 0.001 * distance)
        # smooth: neighbouring pixels at the same distance differ by far less than the bias
        assert np.abs(np.diff(bias[:, :300], axis=1)).max() < 2e-4
    assert np.std([b[0, 0] for b in biases]) > 1e-3  # it changes from capture to capture


def test_out_of_range_and_grazing_pixels_read_zero() -> None:
    kinect = SimulatedKinect(CAMERA, noise=True)
    rng = np.random.default_rng(0)
    assert not kinect.capture([_wall(0.3)], rng).depth.any()  # nearer than 0.5 m
    assert not kinect.capture([_wall(4.5)], rng).depth.any()  # beyond 3.86 m
    centre = (slice(268, 308), slice(300, 340))
    assert np.all(kinect.capture([_wall(1.5, np.radians(30))], rng).depth[centre] > 0)
    assert not kinect.capture([_wall(1.5, np.radians(86))], rng).depth[centre].any()
    assert not SimulatedKinect(CAMERA, noise=False).capture([_wall(0.3)], rng).depth.any()


def test_same_seed_gives_the_same_images() -> None:
    obj = make_object("open_bin", 1)
    T = random_table_pose(obj, np.random.default_rng(0), CONFIG)
    a = render_object_views(obj, T, CONFIG, np.random.default_rng(5))
    b = render_object_views(obj, T, CONFIG, np.random.default_rng(5))
    c = render_object_views(obj, T, CONFIG, np.random.default_rng(6))
    for fa, fb, fc in zip(a, b, c):
        np.testing.assert_array_equal(fa.depth, fb.depth)
        assert not np.array_equal(fa.depth, fc.depth)


def test_empty_scene_mesh_raises() -> None:
    with pytest.raises(SceneError):
        SimulatedKinect(CAMERA).capture([trimesh.Trimesh()], np.random.default_rng(0))
