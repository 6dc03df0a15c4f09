"""Simulated Azure Kinect: ideal geometry, noise model, invalid pixels, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import open3d as o3d
import pytest
import trimesh
from scipy.ndimage import maximum_filter, minimum_filter

from perception.frame import Frame
from robots.cell_config import load_cell_config
from sim_cell.errors import SceneError
from sim_cell.kinect import (
    SimulatedKinect,
    build_scene,
    camera_intrinsics,
    frame_points,
    render_object_views,
    table_mesh,
)
from sim_cell.kinect_noise import KINECT_ERRORS, KinectNoiseModel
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
    _, _, _ideal, noisy = scene_views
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


# --- the Kinect's device errors (options, off by default) ---------------------------------


def test_device_errors_are_off_by_default() -> None:
    model = KinectNoiseModel()
    assert model.camera_bias("kinect_left") == (0.0, 0.0)
    assert model.flying_pixel_fraction == 0.0 and model.multipath_max == 0.0


def test_per_camera_bias_is_fixed_per_device_and_measured_on_a_wall() -> None:
    model = dataclasses.replace(
        KinectNoiseModel(),
        offset_max=0.0,
        field_max=0.0,
        scale_max=0.0,
        camera_scale_std=0.002,
        camera_offset_std=0.003,
    )
    left, right = model.camera_bias("kinect_left"), model.camera_bias("kinect_right")
    assert left == model.camera_bias("kinect_left") and left != right  # fixed per camera, differs between them
    assert dataclasses.replace(model, camera_seed=3).camera_bias("kinect_left") != left
    kinect = SimulatedKinect(CAMERA, noise=True, noise_model=model)
    ideal = SimulatedKinect(CAMERA, noise=False)
    rng = np.random.default_rng(0)
    for depth in (1.0, 2.0):
        scene = build_scene([_wall(depth)])
        centre = (slice(268, 308), slice(300, 340))
        error = float(
            np.mean(kinect.capture_scene(scene, rng).depth[centre] - ideal.capture_scene(scene, rng).depth[centre])
        )
        scale, offset = left
        assert error == pytest.approx(offset + scale * depth, abs=4e-4)


def test_flying_pixels_read_between_foreground_and_background(scene_views: tuple) -> None:
    obj, T, ideal, _ = scene_views
    model = dataclasses.replace(
        KinectNoiseModel(),
        flying_pixel_fraction=1.0,
        random_std_near=1e-4,
        random_std_far=1e-4,
        offset_max=0.0,
        field_max=0.0,
        scale_max=0.0,
    )
    meshes = [obj.mesh_in_world(T), *table_mesh(CONFIG, floor=False)]
    frame = SimulatedKinect(CAMERA, noise=True, noise_model=model).capture(meshes, np.random.default_rng(0))
    clean = ideal[0].depth
    edges = KinectNoiseModel().edge_mask(clean, clean > 0)
    both = edges & (frame.depth > 0)
    assert both.sum() > 0.5 * (edges & (minimum_filter_3(clean) > 0)).sum()  # most mixed pixels now read
    low, high = minimum_filter_3(clean)[both], maximum_filter_3(clean)[both]
    assert np.all(frame.depth[both] >= low - 0.003) and np.all(frame.depth[both] <= high + 0.003)


def minimum_filter_3(depth: np.ndarray) -> np.ndarray:
    return minimum_filter(np.where(depth > 0, depth, np.inf), size=3, mode="nearest")


def maximum_filter_3(depth: np.ndarray) -> np.ndarray:
    return maximum_filter(depth, size=3, mode="nearest")


def test_multipath_lengthens_concave_corners_only() -> None:
    """A floor and a wall meeting at 90 deg, seen from 45 deg: the crease reads long, the planes do not."""
    model = dataclasses.replace(KinectNoiseModel(), multipath_max=0.006)
    T_world_camera = CAMERA.T_world_camera
    floor = trimesh.creation.box([2.0, 2.0, 0.02], transform=trimesh.transformations.translation_matrix([0, 0, -0.01]))
    wall = trimesh.creation.box([2.0, 0.02, 1.0], transform=trimesh.transformations.translation_matrix([0, -0.01, 0.5]))
    scene = build_scene([floor, wall])
    kinect = SimulatedKinect(dataclasses.replace(CAMERA, T_world_camera=T_world_camera), noise=False)
    depth = kinect.capture_scene(scene, np.random.default_rng(0)).depth
    hit = depth > 0
    bias = model.multipath_bias(depth, hit, model.edge_mask(depth, hit))
    assert 0.003 < bias.max() <= 0.006
    assert np.all(bias >= 0)
    points = frame_points(Frame(depth, camera_intrinsics(CAMERA), T_world_camera, "k"))
    crease = (np.abs(points[:, 1]) < 0.02) & (np.abs(points[:, 2]) < 0.02)
    flat = (np.abs(points[:, 1]) > 0.25) | (points[:, 2] > 0.25)
    values = bias[hit]
    assert np.median(values[crease]) > 0.002 and np.percentile(values[flat], 99) < 5e-4


def test_named_error_settings_have_the_device_errors_on() -> None:
    for name in ("kinect", "kinect_b"):
        model = KINECT_ERRORS[name]
        assert model.camera_scale_std > 0 and model.flying_pixel_fraction > 0 and model.multipath_max > 0
    assert KINECT_ERRORS["default"] == KinectNoiseModel()
