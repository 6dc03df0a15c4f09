"""Training data: objects on the table, two Kinect views, analytic single and bimanual grasps.

For object number i of a dataset with seed S (all randomness from `default_rng([S, i])`,
so a file does not depend on the number of workers or on which objects were done before):

1. the object: family FAMILIES[i % len(FAMILIES)] (`make_object`), or the i-th mesh of
   `mesh_dir` (cycling, sorted by name) scaled to a random size in `MESH_SIZE_RANGE`;
2. a random stable resting pose on the table, T_world_object (`random_table_pose`);
3. both simulated Kinects' depth frames (with noise), back-projected to the world frame,
   cropped to the object's bounding box (+3 cm) above the table top (z > 1 cm, which
   the Kinect noise on the table top does not reach), at most `n_cloud_points`;
4. antipodal single grasps (`grasping.sampler`), without those whose gripper would go
   through the table top at that pose;
5. every admissible pair scored with the DA2 metrics (`BimanualPairMatcher.score_pairs`,
   gravity taken from the pose), and `n_pairs` of them kept: the best half by combined
   quality, the other half spread evenly over the quality ranks of the rest (a
   quality-stratified sample like DA2's, so the network also sees mediocre pairs);
6. dense labels (`grasping.dense_labels`) of `dense_points` random cloud points: the
   grasps anchored on each observed point, those whose gripper would go into the table
   removed, and DA2 scores of `dense_partners` random partners per graspable point;
7. simulated lifts of `outcome_pairs` of those pairs (`sim_cell.physics_labels`), drawn
   from their own generator `default_rng([S, i, OUTCOME_STREAM])`, so that adding them
   to an existing file (`python -m sim_cell.physics_labels`) gives the same bytes.

Files are DIR/object_00000.h5 ... (format in `grasping.dataset`), each written under a
temporary name and renamed when complete. DIR/dataset.json, written before any object,
records the settings (`sim_cell.dataset_settings`); a rerun with the same settings
resumes: it checks every existing file in full, keeps the whole ones and redoes the
rest; a rerun with other settings is refused. DIR/splits.json splits the objects that
really are there into train / val / test.

The objects are scheduled by an executor (`ObjectExecutor`): local processes by default
(`LocalPoolExecutor`), or Ray tasks (`sim_cell.ray_generation.RayExecutor`, `cell dataset
--ray`). Every executor runs the same per-object function, so the files do not depend
on which one made them.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from tqdm import tqdm

from grasping.dataset import (
    DenseRecord,
    ObjectRecord,
    check_object_file,
    split_objects,
    write_object_file,
    write_splits,
)
from grasping.dense_labels import DEFAULT_ROTATIONS, label_points, sample_label_pairs
from grasping.errors import DatasetError
from grasping.gripper_collision import ObjectCollisionModel, gripper_boxes
from grasping.pair_matcher import DEFAULT_MIN_DISTANCE, BimanualPairMatcher, GraspContacts, PairScores
from grasping.quality import DEFAULT_FRICTION
from grasping.sampler import AntipodalGrasps, sample_antipodal
from robots.cell_config import load_cell_config
from sim_cell.dataset_settings import check_resume, dataset_settings, write_settings
from sim_cell.errors import ObjectError, SimCellError
from sim_cell.kinect import frame_points, render_object_views
from sim_cell.objects import FAMILIES, load_mesh_object, make_object, readable_mesh_files
from sim_cell.physics_labels import physics_labels
from sim_cell.placement import random_table_pose

if TYPE_CHECKING:
    import trimesh

    from robots.cell_config import CellConfig
    from sim_cell.objects import SimObject

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
MESH_SIZE_RANGE = (0.4, 1.0)  # [m] largest extent of an imported mesh
CLOUD_MIN_Z = 0.01  # [m] above the table top
CLOUD_BOX_MARGIN = 0.03  # [m] around the object's bounding box
TABLE_CLEARANCE = 0.002  # [m] the gripper's lowest point must stay above the table top
OUTCOME_STREAM = 11  # the simulated lifts' own random stream (module doc, step 7)


class DatasetGenerationError(SimCellError):
    """Dataset generation was given bad arguments (counts, folders, meshes)."""


@dataclass(frozen=True)
class GenerationConfig:
    """What to produce per object (see module doc)."""

    n_grasps: int = 512
    n_pairs: int = 2001
    n_cloud_points: int = 4096
    friction: float = DEFAULT_FRICTION
    rotations: int = 4
    min_distance: float = DEFAULT_MIN_DISTANCE  # [m] between the two grasp centres
    tip_probability: float = 0.2  # chance of resting on another stable face than upright
    noise: bool = True  # Kinect noise model on the depth images
    dense_points: int = 2048  # cloud points given dense labels (0: none)
    dense_rotations: int = DEFAULT_ROTATIONS  # approach directions labelled per point
    dense_partners: int = 16  # scored random partners per graspable labelled point
    outcome_pairs: int = 0  # dense pairs whose lift is simulated (0: none)


class ObjectResult(NamedTuple):
    """Outcome of one object: file name, seconds taken, counts, error message ('' if fine)."""

    index: int
    file: str
    seconds: float
    n_grasps: int
    n_pairs: int
    n_points: int
    error: str


@dataclass(frozen=True)
class DatasetSummary:
    out: str
    n_objects: int
    written: int
    skipped: int
    failed: list[str]
    seconds: float
    seconds_per_object: float
    splits: dict[str, int]
    redone: list[str] = field(default_factory=list)  # existing files that were not whole, and why


def object_file_name(index: int) -> str:
    return f"object_{index:05d}.h5"


def find_meshes(mesh_dir: str | Path) -> list[Path]:
    """Mesh files (OBJ, STL, PLY, GLB, GLTF, OFF) in `mesh_dir` that can be imported, sorted by name."""
    folder = Path(mesh_dir)
    if not folder.is_dir():
        raise DatasetGenerationError(f"mesh folder {str(folder)!r} does not exist")
    try:
        meshes, skipped = readable_mesh_files(folder)
    except ObjectError as error:  # no mesh file at all
        raise DatasetGenerationError(str(error)) from None
    for s in skipped:  # a broken file is skipped with its reason, the others are used
        print(f"--mesh-dir: skipping {s.path.name}: {s.reason}", file=sys.stderr)
    if not meshes:
        raise DatasetGenerationError(
            f"no mesh files that can be imported ({', '.join(MESH_SUFFIXES)}) in {str(folder)!r}"
        )
    return meshes


def table_free(grasps_T_world: np.ndarray, widths: np.ndarray, clearance: float = TABLE_CLEARANCE) -> np.ndarray:
    """(N,) bool: whose gripper boxes all stay above the table top z = 0 (poses T_world_grasp)."""
    centres, halves = gripper_boxes(widths)  # grasp frame, (N, 5, 3)
    R = grasps_T_world[:, :3, :3]
    z = np.einsum("nj,nbj->nb", R[:, 2, :], centres) + grasps_T_world[:, None, 2, 3]
    reach = np.einsum("nj,nbj->nb", np.abs(R[:, 2, :]), halves)
    return np.all(z - reach >= clearance, axis=1)


def select_pairs(scores: PairScores, n_pairs: int) -> np.ndarray:
    """Indices into `scores`: the best half by quality, the rest evenly over the others' ranks."""
    order = np.argsort(-scores.quality, kind="stable")
    if len(order) <= n_pairs:
        return order
    n_best = (n_pairs + 1) // 2
    rest = order[n_best:]
    spread = rest[np.round(np.linspace(0, len(rest) - 1, n_pairs - n_best)).astype(np.int64)]
    return np.concatenate([order[:n_best], spread])


def object_cloud(
    obj: SimObject,
    T_world_object: np.ndarray,
    cell_config: CellConfig,
    rng: np.random.Generator,
    config: GenerationConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Two-view world-frame cloud of the object, (N, 3) [m], and each point's camera index (N,)."""
    frames = render_object_views(obj, T_world_object, cell_config, rng, noise=config.noise)
    world_vertices = obj.mesh.vertices @ T_world_object[:3, :3].T + T_world_object[:3, 3]
    lo = world_vertices.min(axis=0) - CLOUD_BOX_MARGIN
    hi = world_vertices.max(axis=0) + CLOUD_BOX_MARGIN
    points, cameras = [], []
    for k, frame in enumerate(frames):
        p = frame_points(frame)
        keep = np.all((p >= lo) & (p <= hi), axis=1) & (p[:, 2] > CLOUD_MIN_Z)
        points.append(p[keep])
        cameras.append(np.full(int(keep.sum()), k, np.int8))
    points, cameras = np.concatenate(points), np.concatenate(cameras)
    if len(points) > config.n_cloud_points:
        pick = np.sort(rng.choice(len(points), size=config.n_cloud_points, replace=False))
        points, cameras = points[pick], cameras[pick]
    return points.astype(np.float32), cameras


def annotate_object(
    mesh: trimesh.Trimesh | ObjectCollisionModel,
    com: np.ndarray,
    T_world_object: np.ndarray,
    rng: np.random.Generator,
    config: GenerationConfig = GenerationConfig(),
) -> tuple[AntipodalGrasps, PairScores, np.ndarray]:
    """The analytic labels of one object at one pose (object frame).

    Returns:
        the single grasps (with contacts), the scores of every admissible pair over them,
        and the indices into those scores of the `n_pairs` pairs kept.
    """
    model = mesh if isinstance(mesh, ObjectCollisionModel) else ObjectCollisionModel(mesh)
    # Oversample: some grasps will be lost to the table at this pose.
    found = sample_antipodal(model, int(config.n_grasps * 1.5), rng, config.friction, config.rotations)
    if len(found):
        free = table_free(T_world_object @ found.grasps.poses, found.grasps.widths)
        found = found.select(np.flatnonzero(free))
    if len(found) > config.n_grasps:
        found = found.select(np.sort(rng.choice(len(found), size=config.n_grasps, replace=False)))
    gravity_object = T_world_object[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    matcher = BimanualPairMatcher(
        model,
        com,
        config.friction,
        config.min_distance,
        gravity=gravity_object,
        check_object_collision=False,  # the sampler kept only collision-free grasps
    )
    contacts = GraspContacts(found.contacts, found.normals, np.ones(len(found), bool))
    scores = matcher.score_pairs(found.grasps, contacts)
    return found, scores, select_pairs(scores, config.n_pairs)


def dense_labels(
    model: ObjectCollisionModel,
    com: np.ndarray,
    T_world_object: np.ndarray,
    points_world: np.ndarray,
    rng: np.random.Generator,
    config: GenerationConfig = GenerationConfig(),
) -> DenseRecord | None:
    """Dense labels of `config.dense_points` random points of the cloud (N, 3) (see module doc)."""
    if config.dense_points <= 0 or len(points_world) == 0:
        return None
    n = min(config.dense_points, len(points_world))
    index = np.sort(rng.choice(len(points_world), size=n, replace=False))
    points_object = (points_world[index] - T_world_object[:3, 3]) @ T_world_object[:3, :3]
    labels = label_points(model, points_object, config.dense_rotations, config.friction)
    poses = T_world_object @ labels.grasp_poses().reshape(-1, 4, 4)
    above = table_free(poses, np.repeat(labels.width, config.dense_rotations)).reshape(n, -1)
    labels = labels._replace(valid=labels.valid & above)
    gravity_object = T_world_object[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    torque_scale = float(np.linalg.norm(model.mesh.vertices - com, axis=1).max())
    pairs = sample_label_pairs(
        labels, com, gravity_object, torque_scale, config.dense_partners, rng, config.min_distance, config.friction
    )
    return DenseRecord(index, labels, pairs)


def with_outcomes(
    obj: SimObject, T_world_object: np.ndarray, dense: DenseRecord | None, index: int, seed: int, n_pairs: int
) -> DenseRecord | None:
    """The dense record with simulated lifts of `n_pairs` of its pairs (module doc, step 7)."""
    if dense is None or n_pairs <= 0:
        return dense

    rng = np.random.default_rng([int(seed), int(index), OUTCOME_STREAM])
    return replace(dense, outcomes=physics_labels(obj, T_world_object, dense, n_pairs, rng))


def make_dataset_object(index: int, seed: int, mesh_paths: list[Path] | None) -> SimObject:
    """Object number `index` of a dataset with `seed` (procedural family or imported mesh)."""
    object_seed = (int(seed) * 1_000_003 + int(index)) % (2**31)
    if mesh_paths:
        size_rng = np.random.default_rng([int(seed), int(index), 7])
        return load_mesh_object(mesh_paths[index % len(mesh_paths)], float(size_rng.uniform(*MESH_SIZE_RANGE)))
    return make_object(FAMILIES[index % len(FAMILIES)], object_seed)


def generate_object(
    index: int,
    seed: int,
    out: Path,
    mesh_paths: list[Path] | None = None,
    config: GenerationConfig = GenerationConfig(),
) -> ObjectResult:
    """Build, render, annotate and write object `index` (see module doc)."""
    start = time.perf_counter()
    name = object_file_name(index)
    rng = np.random.default_rng([int(seed), int(index)])
    obj = make_dataset_object(index, seed, mesh_paths)
    cell_config = load_cell_config()
    T_world_object = random_table_pose(obj, rng, cell_config, tip_probability=config.tip_probability)
    points, cameras = object_cloud(obj, T_world_object, cell_config, rng, config)
    model = ObjectCollisionModel(obj.mesh)
    found, scores, keep = annotate_object(model, obj.com, T_world_object, rng, config)
    dense = dense_labels(model, obj.com, T_world_object, points.astype(np.float64), rng, config)
    dense = with_outcomes(obj, T_world_object, dense, index, seed, config.outcome_pairs)
    i, j = scores.i[keep], scores.j[keep]
    poses, widths = found.grasps.poses, found.grasps.widths
    source = str(mesh_paths[index % len(mesh_paths)].name) if mesh_paths else f"{obj.name}.procedural"
    record = ObjectRecord(
        object_file=source,
        object_scale=1.0,
        pair_transforms=np.stack([poses[i], poses[j]], axis=1),
        force_closure=scores.force_closure[keep],
        dexterity=scores.dexterity[keep],
        torque=scores.torque[keep],
        pair_widths=np.stack([widths[i], widths[j]], axis=1),
        pair_contacts=np.concatenate([found.contacts[i], found.contacts[j]], axis=1),
        pair_indices=np.stack([i, j], axis=1).astype(np.int32),
        vertices=np.asarray(obj.mesh.vertices, np.float64),
        faces=np.asarray(obj.mesh.faces, np.int32),
        com=np.asarray(obj.com, np.float64),
        mass=float(obj.mass),
        name=obj.name,
        family=obj.family,
        seed=int(seed),
        T_world_object=T_world_object,
        grasp_poses=poses,
        grasp_widths=widths,
        grasp_contacts=found.contacts,
        grasp_normals=found.normals,
        cloud_points=points,
        cloud_camera=cameras,
        dense=dense,
    )
    write_object_file(out / name, record)
    return ObjectResult(index, name, time.perf_counter() - start, len(found), len(keep), len(points), "")


class GenerationTask(NamedTuple):
    """One object to make: its index, the dataset seed, the folder its file goes to, the meshes, the settings."""

    index: int
    seed: int
    out: str
    mesh_paths: list[Path] | None
    config: GenerationConfig


ObjectExecutor = Callable[[Sequence[GenerationTask]], Iterator[ObjectResult]]
"""Runs tasks and yields each one's result, in any order, once its file is in `task.out`
(or with `error` set); `generate_dataset` writes nothing per object itself."""


def run_generation_task(task: GenerationTask) -> ObjectResult:
    """The per-object work of every executor: `generate_object`, its failure reported, not raised."""
    index, seed, out, mesh_paths, config = task
    try:
        return generate_object(index, seed, Path(out), mesh_paths, config)
    except Exception as error:  # report and go on: one bad mesh must not stop the run
        return ObjectResult(index, object_file_name(index), 0.0, 0, 0, 0, f"{type(error).__name__}: {error}")


@dataclass(frozen=True)
class LocalPoolExecutor:
    """Tasks in `workers` processes of this machine (1: in this process)."""

    workers: int

    def __call__(self, tasks: Sequence[GenerationTask]) -> Iterator[ObjectResult]:
        if self.workers == 1 or len(tasks) <= 1:
            yield from map(run_generation_task, tasks)
            return
        context = multiprocessing.get_context("spawn")  # no forked torch / Open3D state
        with context.Pool(min(self.workers, len(tasks))) as pool:
            yield from pool.imap_unordered(run_generation_task, tasks)


def generate_dataset(
    out: str | Path,
    n_objects: int,
    seed: int,
    mesh_dir: str | Path | None = None,
    workers: int | None = None,
    config: GenerationConfig = GenerationConfig(),
    progress: bool = True,
    executor: ObjectExecutor | None = None,
) -> DatasetSummary:
    """Generate (or resume) a dataset of `n_objects` objects in folder `out` (see module doc).

    Args:
        workers: processes (default: all cores); 1 runs in this process.
        progress: show a tqdm bar on stderr.
        executor: what runs the objects (default: `LocalPoolExecutor(workers)`).
    """
    if isinstance(n_objects, bool) or int(n_objects) != n_objects or n_objects < 1:
        raise DatasetGenerationError(f"number of objects must be a positive integer, got {n_objects!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise DatasetGenerationError(f"seed must be a non-negative integer, got {seed!r}")
    if config.n_grasps < 2 or config.n_pairs < 1 or config.n_cloud_points < 1:
        raise DatasetGenerationError(f"need n_grasps >= 2, n_pairs >= 1, n_cloud_points >= 1; got {asdict(config)}")
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise DatasetGenerationError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetGenerationError(f"output {str(out)!r} is a file, not a folder")
    mesh_paths = find_meshes(mesh_dir) if mesh_dir is not None else None
    settings = dataset_settings(seed, n_objects, mesh_dir, mesh_paths, config)
    check_resume(out, settings, len(list(out.glob("*.h5"))) if out.is_dir() else 0)
    out.mkdir(parents=True, exist_ok=True)
    write_settings(out, settings)  # first: every object file in the folder is made with these
    for stale in [*out.glob("*.h5.tmp"), *out.glob("*.json.tmp")]:  # left by an interrupted run
        stale.unlink()
    names = [object_file_name(i) for i in range(n_objects)]
    redone = _damaged_files(out, names, int(seed), progress)
    pending = [i for i in range(n_objects) if not (out / names[i]).is_file() or names[i] in redone]
    start = time.perf_counter()
    tasks = [GenerationTask(i, int(seed), str(out), mesh_paths, config) for i in pending]
    run_tasks = LocalPoolExecutor(workers) if executor is None else executor
    results: list[ObjectResult] = []
    bar = tqdm(total=len(tasks), desc="objects", unit="obj", file=sys.stderr, disable=not progress)
    for result in run_tasks(tasks) if tasks else ():
        results.append(result)
        bar.update(1)
    bar.close()
    elapsed = time.perf_counter() - start
    failed = [f"{r.file}: {r.error}" for r in sorted(results, key=lambda r: r.index) if r.error]
    written = [r for r in results if not r.error]
    done_now = {r.file for r in written}
    waiting = set(pending)
    done = [n for i, n in enumerate(names) if n in done_now or i not in waiting]  # whole files only
    splits = split_objects(done, int(seed))
    write_splits(out, splits, {"seed": int(seed), "n_objects": int(n_objects), "config": settings["config"]})
    per_object = float(np.mean([r.seconds for r in written])) if written else 0.0
    return DatasetSummary(
        out=str(out),
        n_objects=int(n_objects),
        written=len(written),
        skipped=n_objects - len(pending),
        failed=failed,
        seconds=elapsed,
        seconds_per_object=per_object,
        splits={k: len(v) for k, v in splits.items()},
        redone=[f"{name}: {why}" for name, why in sorted(redone.items())],
    )


def _damaged_files(out: Path, names: list[str], seed: int, progress: bool) -> dict[str, str]:
    """{file name: what is wrong} for each existing object file that is not whole (`check_object_file`)."""
    existing = [name for name in names if (out / name).is_file()]
    damaged = {}
    for name in tqdm(existing, desc="checking", unit="obj", file=sys.stderr, disable=not progress or not existing):
        try:
            check_object_file(out / name, seed=seed)
        except DatasetError as error:
            damaged[name] = str(error)
    return damaged
