"""The meshcat preview of what the cell is about to do.

One scene: the table, both arms (their collision capsules and the gripper boxes, the
same shapes the planner checks), the object cloud, the top pairs coloured by predicted
quality (red = low, green = high), the chosen pair highlighted in blue, the object mesh
where it is known (simulation), and the plan as a meshcat animation of the arms.

`write_preview(path, ...)` saves a self-contained HTML page (`Visualizer.static_html()`:
three.js and the scene inlined, opens from file://); `meshcat_visualizer(host)` runs the
live server (`cell.preview_server`: loopback unless another host is asked for, stopped
on every way out of the `with` block, and ending itself if this process dies).
"""

from __future__ import annotations

import contextlib
import io
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cell.errors import CellError
from cell.preview_server import start_server, stop_server
from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper
from robots.collision_shapes import ArmShape, table_box
from robots.placed_shapes import arm_shape_poses

if TYPE_CHECKING:  # types only: meshcat and trimesh load where a preview is drawn
    import trimesh
    from meshcat import Visualizer

    from cell.report import Artifacts, Report
    from planning.pick_lift_plan import PickLiftPlan
    from robots.cell_model import CellModel
    from sim_cell.sim_cell import TrackSample

ARM_COLOR = 0xB4B8C0
GRIPPER_COLOR = 0x303030
TABLE_COLOR = 0x9A7448
CHOSEN_COLOR = 0x1F5FFF
OBJECT_COLOR = 0xC8A070
CLOUD_COLOR = (0.15, 0.55, 0.85)


@dataclass(frozen=True)
class MotionTrack:
    """What happened, sampled over time (a simulated run): t (K,) [s], q (K, 12) [rad],
    widths (K, 2) [m], T_world_object (K, 4, 4) or None."""

    t: np.ndarray
    q: np.ndarray
    widths: np.ndarray
    T_world_object: np.ndarray | None = None

    @staticmethod
    def from_samples(samples: list[TrackSample]) -> MotionTrack | None:
        """From `sim_cell.sim_cell.TrackSample`s (None when there are none)."""
        if not samples:
            return None
        object_poses = [s.T_world_object for s in samples if s.T_world_object is not None]
        poses = None if samples[0].T_world_object is None else np.stack(object_poses)
        return MotionTrack(
            np.array([s.t for s in samples]),
            np.stack([s.q for s in samples]),
            np.stack([s.widths for s in samples]),
            poses,
        )


@dataclass(frozen=True)
class PreviewContent:
    """What a preview shows; everything but `cell` is optional.

    cell: `robots.CellModel`. q: (12,) [rad] arm pose shown when there is no plan.
    points: (N, 3) object cloud [m]. pairs: ranked pairs (the best `top_n` are drawn).
    chosen: the pair the plan executes. plan: `planning.PickLiftPlan` (animated).
    track: what a simulated run did (animated instead of the plan, object included).
    object_mesh: trimesh in the world frame, or in the object frame when `track` moves it.
    """

    cell: CellModel
    q: np.ndarray | None = None
    points: np.ndarray | None = None
    pairs: tuple[BimanualGrasp, ...] = ()
    chosen: BimanualGrasp | None = None
    plan: PickLiftPlan | None = None
    object_mesh: trimesh.Trimesh | None = None
    track: MotionTrack | None = None
    top_n: int = 10
    fps: float = 10.0


def quality_color(quality: np.ndarray) -> np.ndarray:
    """(K,) qualities -> (K, 3) RGB in [0, 1], red (lowest of the set) to green (highest)."""
    q = np.asarray(quality, dtype=np.float64)
    span = q.max() - q.min() if q.size else 0.0
    s = (q - q.min()) / span if span > 1e-12 else np.ones_like(q)
    return np.stack([1.0 - s, 0.25 + 0.65 * s, 0.15 * np.ones_like(s)], axis=-1)


def _hex(rgb: np.ndarray) -> int:
    r, g, b = (np.clip(np.asarray(rgb), 0, 1) * 255).astype(int)
    return int(r) << 16 | int(g) << 8 | int(b)


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


# meshcat's cylinder runs along its local y; the capsules' axis is their z.
_Z_TO_Y = _rot_x(np.pi / 2)


def gripper_segments(T_world_grasp: np.ndarray, width: float) -> np.ndarray:
    """The gripper as 4 line segments (palm stem, cross bar, two fingers): (8, 3) end points [m], world."""
    cp = gripper.control_points(width)  # base, left base, right base, left tip, right tip
    stem = np.array([[0.0, 0.0, -0.06], [0.0, 0.0, 0.0]])
    local = np.concatenate([stem, cp[[1, 2]], cp[[1, 3]], cp[[2, 4]]])  # (8, 3) = 4 segments
    return local @ T_world_grasp[:3, :3].T + T_world_grasp[:3, 3]


def _arm_poses(
    content: PreviewContent, q: np.ndarray, widths: tuple[float, float]
) -> dict[str, list[tuple[ArmShape, np.ndarray]]]:
    out = {}
    for k, arm in enumerate(content.cell.config.arms):
        out[arm.name] = arm_shape_poses(arm.T_world_base, q[6 * k : 6 * k + 6], widths[k])
    return out


def _shape_transforms(shape: ArmShape, T: np.ndarray) -> list[tuple[str, np.ndarray]]:
    if shape.kind == "capsule":
        half = shape.size[1] / 2
        ends = [np.eye(4), np.eye(4)]
        ends[0][2, 3], ends[1][2, 3] = -half, half
        return [("body", T @ _Z_TO_Y), ("end0", T @ ends[0]), ("end1", T @ ends[1])]
    return [("body", T)]


def _add_arms(vis: Visualizer, content: PreviewContent, q: np.ndarray, widths: tuple[float, float]) -> None:
    import meshcat.geometry as g  # meshcat loads only when a preview is drawn

    for arm, shapes in _arm_poses(content, q, widths).items():
        for shape, T in shapes:
            is_gripper = shape.frame == "grasp"
            material = g.MeshLambertMaterial(color=GRIPPER_COLOR if is_gripper else ARM_COLOR)
            node = vis["cell"][arm][shape.name]
            if shape.kind == "capsule":
                radius, length = float(shape.size[0]), float(shape.size[1])
                node["body"].set_object(g.Cylinder(length, radius), material)
                node["end0"].set_object(g.Sphere(radius), material)
                node["end1"].set_object(g.Sphere(radius), material)
            else:
                node["body"].set_object(g.Box(2 * np.asarray(shape.size, float)), material)
            for part, T_part in _shape_transforms(shape, T):
                node[part].set_transform(T_part)


def _animate(vis: Visualizer, content: PreviewContent) -> int:
    """The plan's motion, or the recorded track (arms, grippers, object), as a meshcat animation."""
    from meshcat.animation import Animation

    track = content.track
    if track is not None:
        fps = 1.0 / max(float(np.median(np.diff(track.t))), 1e-3) if len(track.t) > 1 else content.fps
        samples = [(track.q[k], tuple(track.widths[k]), None if track.T_world_object is None else track.T_world_object[k])
                   for k in range(len(track.t))]  # fmt: skip
    else:
        plan, fps = content.plan, content.fps
        if plan is None:
            raise CellError("a preview animation needs a plan or a track")
        times = np.arange(0.0, plan.duration + 1e-9, 1.0 / fps)
        samples = [
            (plan.sample(float(t)), tuple(float(np.interp(t, plan.t, plan.widths[:, k])) for k in range(2)), None)
            for t in times
        ]
    animation = Animation(default_framerate=fps)
    for frame, (q, widths, T_object) in enumerate(samples):
        with animation.at_frame(vis, frame) as f:
            for arm, shapes in _arm_poses(content, q, widths).items():
                for shape, T in shapes:
                    for part, T_part in _shape_transforms(shape, T):
                        f["cell"][arm][shape.name][part].set_transform(T_part)
            if T_object is not None:
                f["object"].set_transform(T_object)
    vis.set_animation(animation, play=True, repetitions=1000)
    return len(samples)


def _add_pairs(vis: Visualizer, content: PreviewContent) -> None:
    import meshcat.geometry as g

    pairs = list(content.pairs)[: content.top_n]
    if pairs:
        colors = quality_color(np.array([p.quality for p in pairs]))
        for i, (pair, rgb) in enumerate(zip(pairs, colors)):
            segments = np.concatenate([gripper_segments(gr.pose, gr.width) for gr in (pair.first, pair.second)])
            vis["pairs"][f"pair_{i:03d}"].set_object(
                g.LineSegments(g.PointsGeometry(segments.T.astype(np.float32)), g.LineBasicMaterial(color=_hex(rgb)))
            )
    if content.chosen is not None:
        material = g.MeshLambertMaterial(color=CHOSEN_COLOR, opacity=0.85, transparent=True)
        for name, grasp in (("first", content.chosen.first), ("second", content.chosen.second)):
            for box in gripper.collision_boxes(grasp.width):
                node = vis["chosen"][name][box.name]
                node.set_object(g.Box(2 * box.half_extents), material)
                node.set_transform(grasp.pose @ box.T_grasp_box)


def build_scene(vis: Visualizer, content: PreviewContent) -> dict[str, int]:
    """Fill a meshcat `Visualizer` with `content`; returns counts of what was drawn."""
    import meshcat.geometry as g

    cell = content.cell
    # Camera: in front of the table, slightly to the left, looking at the cell origin.
    # ("rotated" is meshcat's y-up frame: (x, y, z) there is (x, -z, y) in the cell.)
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [1.35, 1.05, -0.75])
    half, T_table = table_box(cell.config)
    vis["cell"]["table"].set_object(g.Box(2 * half), g.MeshLambertMaterial(color=TABLE_COLOR))
    vis["cell"]["table"].set_transform(T_table)
    plan = content.plan
    if content.track is not None:
        q0, w0 = content.track.q[0], (float(content.track.widths[0, 0]), float(content.track.widths[0, 1]))
    elif plan is not None:
        q0, w0 = plan.q[0], (float(plan.widths[0, 0]), float(plan.widths[0, 1]))
    else:
        q0 = cell.q_home if content.q is None else np.asarray(content.q, float)
        w0 = (gripper.MAX_OPENING, gripper.MAX_OPENING)
    _add_arms(vis, content, q0, w0)
    counts = {"points": 0, "pairs": min(len(content.pairs), content.top_n), "frames": 0}
    if content.points is not None and len(content.points):
        pts = np.asarray(content.points, dtype=np.float32)
        colors = np.tile(np.array(CLOUD_COLOR, dtype=np.float32)[:, None], (1, len(pts)))
        vis["cloud"].set_object(g.Points(g.PointsGeometry(pts.T, color=colors), g.PointsMaterial(size=0.008)))
        counts["points"] = len(pts)
    if content.object_mesh is not None:
        mesh = content.object_mesh
        vis["object"].set_object(
            g.TriangularMeshGeometry(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
            g.MeshLambertMaterial(color=OBJECT_COLOR, opacity=0.45, transparent=True),
        )
        if content.track is not None and content.track.T_world_object is not None:
            vis["object"].set_transform(content.track.T_world_object[0])
    _add_pairs(vis, content)
    if plan is not None or content.track is not None:
        counts["frames"] = _animate(vis, content)
    return counts


@contextlib.contextmanager
def meshcat_visualizer(host: str = "127.0.0.1") -> Iterator[Visualizer]:
    """A meshcat `Visualizer` on its own server, its page served on `host` (loopback by
    default), the server stopped on exit (`vis.window.server_proc` is that process)."""
    with warnings.catch_warnings():  # meshcat imports a deprecated pyzmq module
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        from meshcat.visualizer import ViewerWindow

    server = start_server(host)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # it prints its URL
            window = ViewerWindow(zmq_url=server.zmq_url, start_server=False, server_args=[])
        window.server_proc = server.process
        yield meshcat.Visualizer(window=window)
    finally:
        stop_server(server.process)


def check_preview_path(path: str | Path) -> Path:
    """`path` as a `Path` if it names an HTML page (.html, .htm), else `CellError`.

    Commands call this before they do anything else, so a wrong name fails at once."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise CellError(f"the preview is an HTML page; give a path ending in .html, got {str(path)!r}")
    if path.exists() and not path.is_file():
        raise CellError(f"the preview path {str(path)!r} exists and is not a file")
    return path


def write_preview(path: str | Path, content: PreviewContent) -> dict[str, int]:
    """Write the self-contained HTML preview to `path`; returns what was drawn."""
    path = check_preview_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with meshcat_visualizer() as vis:
        counts = build_scene(vis, content)
        html = vis.static_html()
    path.write_text(html)
    counts["bytes"] = len(html)
    return counts


def content_from_report(
    cell: CellModel,
    report: Report,
    object_mesh: trimesh.Trimesh | None = None,
    top_n: int = 10,
    track: MotionTrack | None = None,
) -> PreviewContent:
    """The preview of what a routine `Report` computed (cloud, pairs, plan) and, with
    `track`, of what the simulated run did (`object_mesh` then in the object frame)."""
    return content_from_artifacts(cell, report.artifacts, object_mesh, top_n, track)


def content_from_artifacts(
    cell: CellModel,
    artifacts: Artifacts,
    object_mesh: trimesh.Trimesh | None = None,
    top_n: int = 10,
    track: MotionTrack | None = None,
) -> PreviewContent:
    """The preview of a routine's `cell.report.Artifacts` (cloud, pairs, plan)."""
    points = None if artifacts.cloud is None else np.asarray(artifacts.cloud.points)
    return PreviewContent(
        cell=cell,
        points=points,
        pairs=tuple(artifacts.candidates.top(top_n).to_pairs()),
        chosen=None if artifacts.plan is None else artifacts.plan.pair,
        plan=artifacts.plan,
        object_mesh=object_mesh,
        track=track,
        top_n=top_n,
    )
