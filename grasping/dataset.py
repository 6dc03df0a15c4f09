"""The dataset file format: one HDF5 file per object, DA2's keys plus ours.

DA2 (Zhai et al. 2022) keys, kept so that DA2's own files read the same way:

    grasps/transforms                  (M, 2, 4, 4) the two grippers' poses, object (mesh) frame
    grasps/qualities/Force_closure     (M, 1)
    grasps/qualities/Dexterity         (M, 1)
    grasps/qualities/Torque_optimization (M, 1)
    object/file                        str, the mesh file name
    object/scale                       float, the scale applied to that mesh

Ours (absent from DA2 files; the reader returns None for each):

    grasps/widths        (M, 2) openings [m];  grasps/grasp_points (M, 4, 3) contacts [m]
    grasps/indices       (M, 2) indices of the pair's grasps into single/
    single/poses (K, 4, 4), single/widths (K,), single/contacts (K, 2, 3), single/normals (K, 2, 3)
    object/vertices (V, 3), object/faces (F, 3), object/com (3,), object/mass, object/name,
    object/family, object/seed, object/T_world_object (4, 4)
    cloud/points (N, 3) world frame [m], cloud/camera (N,) index of the camera that saw each
    dense/point_index (L,) which cloud points are labelled; dense/contact, dense/partner
    (L, 3) [m]; dense/normals (L, 2, 3); dense/width (L,) [m]; dense/valid (L, R) uint8;
    dense/surface_distance (L,) [m]; dense/pair_index (P, 2) into the L labels;
    dense/pair_force_closure, dense/pair_dexterity, dense/pair_torque, dense/pair_quality (P,)
    (`grasping.dense_labels`: the grasps anchored on each observed point, and DA2 scores of
    random pairs of them); dense/outcome_pair (Q,) into the pairs, dense/outcome_rotation
    (Q, 2), dense/outcome_success (Q,) uint8: simulated lifts of some of them
    (`sim_cell.physics_labels`)

Frames: the mesh, every grasp and every contact are in the object frame; the point cloud
is in the cell ("world") frame, as the network sees it at run time; `T_world_object` maps
one to the other (`ObjectRecord.pairs_in_world`). Qualities are DA2's three metrics as
`grasping.quality` defines them, each in [0, 1].

Files are written under a temporary name and renamed when complete, so a file that exists
was whole when written; a resumed generation still checks each one (`check_object_file`):
a crash or a full disk can leave a short file behind.

A dataset folder holds the object files, DIR/splits.json (the train / val / test split)
and, when `cell dataset` made it, DIR/dataset.json: the settings it was made with
(`sim_cell.dataset_settings`), so that a resume with other settings is refused.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import trimesh

from grasping.dense_labels import DenseLabels, LabelPairs, PairOutcomes
from grasping.errors import DatasetError
from grasping.grasp_set import GraspSet
from grasping.quality import WEIGHTS

FORMAT_NAME = "bigrasp-cell-object"
FORMAT_VERSION = 1
QUALITY_KEYS = ("Force_closure", "Dexterity", "Torque_optimization")
SPLITS = ("train", "val", "test")
SPLITS_FILE = "splits.json"
SETTINGS_FILE = "dataset.json"
DA2_KEYS = ("grasps/transforms", "object/file", "object/scale") + tuple(f"grasps/qualities/{k}" for k in QUALITY_KEYS)
# What a file made by `cell dataset` holds at least: DA2's keys, what training reads, the seed.
GENERATED_KEYS = DA2_KEYS + (
    "grasps/widths", "grasps/indices", "object/vertices", "object/faces", "object/com", "object/T_world_object",
    "object/seed", "single/poses", "single/widths", "cloud/points", "cloud/camera",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class DenseRecord:
    """Dense labels of some of an object's cloud points (object frame, see module doc).

    point_index: (L,) indices into the record's cloud of the labelled points.
    labels: their `DenseLabels`; pairs: scored pairs of them (indices into the L labels).
    outcomes: simulated lifts of some of the pairs, or None.
    """

    point_index: np.ndarray
    labels: DenseLabels
    pairs: LabelPairs
    outcomes: PairOutcomes | None = None


DENSE_LABEL_KEYS = ("contact", "partner", "normals", "width", "valid", "surface_distance")
DENSE_PAIR_KEYS = ("force_closure", "dexterity", "torque", "quality")


@dataclass(frozen=True, eq=False)
class ObjectRecord:
    """One object's annotations. Fields after `torque` are None in DA2 files.

    pair_transforms: (M, 2, 4, 4) T_object_grasp of both grasps of each pair.
    force_closure, dexterity, torque: (M,) in [0, 1].
    """

    object_file: str
    object_scale: float
    pair_transforms: np.ndarray
    force_closure: np.ndarray
    dexterity: np.ndarray
    torque: np.ndarray
    pair_widths: np.ndarray | None = None
    pair_contacts: np.ndarray | None = None
    pair_indices: np.ndarray | None = None
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)
    com: np.ndarray | None = None
    mass: float | None = None
    name: str | None = None
    family: str | None = None
    seed: int | None = None
    T_world_object: np.ndarray | None = None
    grasp_poses: np.ndarray | None = field(default=None, repr=False)
    grasp_widths: np.ndarray | None = field(default=None, repr=False)
    grasp_contacts: np.ndarray | None = field(default=None, repr=False)
    grasp_normals: np.ndarray | None = field(default=None, repr=False)
    cloud_points: np.ndarray | None = field(default=None, repr=False)
    cloud_camera: np.ndarray | None = field(default=None, repr=False)
    dense: DenseRecord | None = field(default=None, repr=False)

    @property
    def n_pairs(self) -> int:
        return len(self.pair_transforms)

    @property
    def quality(self) -> np.ndarray:
        """(M,) DA2's combined score 0.5 FC + 0.4 Dex + 0.1 Torque."""
        w_fc, w_dex, w_torque = WEIGHTS
        return w_fc * self.force_closure + w_dex * self.dexterity + w_torque * self.torque

    def mesh(self) -> trimesh.Trimesh | None:
        """The object mesh (object frame), or None when the file has none (DA2)."""
        if self.vertices is None or self.faces is None:
            return None
        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def single_grasps(self) -> GraspSet | None:
        """Single grasps T_object_grasp, or None when the file has none."""
        if self.grasp_poses is None or self.grasp_widths is None:
            return None
        return GraspSet(self.grasp_poses, self.grasp_widths)

    def pairs_in_world(self) -> np.ndarray:
        """(M, 2, 4, 4) T_world_grasp of every pair; needs `T_world_object`."""
        if self.T_world_object is None:
            raise DatasetError(f"object {self.object_file!r} has no T_world_object (a DA2 file?)")
        return self.T_world_object @ self.pair_transforms


def _text(value: object) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        return _text(value.item() if value.shape == () else value.reshape(-1)[0])
    return str(value)


def write_object_file(path: str | Path, record: ObjectRecord) -> Path:
    """Write `record` to `path` (an .h5 file) atomically: a temporary file, then a rename."""
    path = Path(path)
    M = len(record.pair_transforms)
    for name in ("force_closure", "dexterity", "torque"):
        if len(getattr(record, name)) != M:
            raise DatasetError(f"{name} has {len(getattr(record, name))} values for {M} pairs")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["version"] = FORMAT_VERSION
        f.attrs["frames"] = "mesh, grasps, contacts: object frame; cloud: world frame; T_world_object maps them"
        grasps = f.create_group("grasps")
        grasps["transforms"] = np.asarray(record.pair_transforms, np.float64).reshape(M, 2, 4, 4)
        qualities = grasps.create_group("qualities")
        for key, values in zip(QUALITY_KEYS, (record.force_closure, record.dexterity, record.torque)):
            qualities[key] = np.asarray(values, np.float64).reshape(M, 1)
        obj = f.create_group("object")
        obj["file"] = record.object_file
        obj["scale"] = float(record.object_scale)
        optional = {
            "grasps/widths": record.pair_widths,
            "grasps/grasp_points": record.pair_contacts,
            "grasps/indices": record.pair_indices,
            "object/vertices": record.vertices,
            "object/faces": record.faces,
            "object/com": record.com,
            "object/T_world_object": record.T_world_object,
            "single/poses": record.grasp_poses,
            "single/widths": record.grasp_widths,
            "single/contacts": record.grasp_contacts,
            "single/normals": record.grasp_normals,
            "cloud/points": record.cloud_points,
            "cloud/camera": record.cloud_camera,
        }
        if record.dense is not None:
            optional.update(_dense_arrays(record.dense))
        for key, value in optional.items():
            if value is not None:
                f.create_dataset(key, data=np.asarray(value), compression="gzip", compression_opts=4)
        for key, value in (("mass", record.mass), ("seed", record.seed)):
            if value is not None:
                obj[key] = value
        for key, value in (("name", record.name), ("family", record.family)):
            if value is not None:
                obj[key] = value
    os.replace(tmp, path)
    return path


def _dense_arrays(dense: DenseRecord) -> dict[str, np.ndarray]:
    arrays = {"dense/point_index": np.asarray(dense.point_index, np.int32)}
    for key in DENSE_LABEL_KEYS:
        value = getattr(dense.labels, key)
        arrays[f"dense/{key}"] = value.astype(np.uint8) if key == "valid" else np.asarray(value, np.float32)
    arrays["dense/pair_index"] = np.stack([dense.pairs.i, dense.pairs.j], axis=1).astype(np.int32)
    for key in DENSE_PAIR_KEYS:
        arrays[f"dense/pair_{key}"] = np.asarray(getattr(dense.pairs, key), np.float32)
    if dense.outcomes is not None:
        arrays["dense/outcome_pair"] = np.asarray(dense.outcomes.pair, np.int32)
        arrays["dense/outcome_rotation"] = np.asarray(dense.outcomes.rotation, np.int8).reshape(-1, 2)
        arrays["dense/outcome_success"] = np.asarray(dense.outcomes.success, np.uint8)
        if dense.outcomes.width_margin is not None:
            arrays["dense/outcome_width_margin"] = np.array([dense.outcomes.width_margin], np.float64)
    return arrays


def _read_dense(f: h5py.File) -> DenseRecord | None:
    if "dense/point_index" not in f:
        return None
    read = {key: np.asarray(f[f"dense/{key}"][()]) for key in DENSE_LABEL_KEYS}
    labels = DenseLabels(**{k: (v.astype(bool) if k == "valid" else v.astype(np.float64)) for k, v in read.items()})
    index = np.asarray(f["dense/pair_index"][()], np.int64).reshape(-1, 2)
    pairs = LabelPairs(
        index[:, 0], index[:, 1], *(np.asarray(f[f"dense/pair_{k}"][()], np.float64) for k in DENSE_PAIR_KEYS)
    )
    outcomes = None
    if "dense/outcome_pair" in f:
        outcomes = PairOutcomes(
            np.asarray(f["dense/outcome_pair"][()], np.int64),
            np.asarray(f["dense/outcome_rotation"][()], np.int64).reshape(-1, 2),
            np.asarray(f["dense/outcome_success"][()]).astype(bool),
            float(f["dense/outcome_width_margin"][0]) if "dense/outcome_width_margin" in f else None,
        )
    return DenseRecord(np.asarray(f["dense/point_index"][()], np.int64), labels, pairs, outcomes)


def read_object_file(path: str | Path) -> ObjectRecord:
    """Read one of our object files or a DA2 file (whose extra fields come back as None)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"dataset file {str(path)!r} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as error:
        raise DatasetError(f"cannot open {str(path)!r} as HDF5: {error}") from error
    with f:
        required = list(DA2_KEYS)
        missing = [key for key in required if key not in f]
        if missing:
            raise DatasetError(f"{str(path)!r} lacks the DA2 key(s) {missing}; a dataset file needs {required}")

        def get(key: str) -> np.ndarray | None:
            return np.asarray(f[key][()]) if key in f else None

        transforms = np.asarray(f["grasps/transforms"][()], np.float64)
        M = len(transforms)
        transforms = transforms.reshape(M, 2, 4, 4)
        q = [np.asarray(f[f"grasps/qualities/{k}"][()], np.float64).reshape(-1) for k in QUALITY_KEYS]
        if any(len(v) != M for v in q):
            raise DatasetError(f"{str(path)!r}: {M} pairs but quality arrays of lengths {[len(v) for v in q]}")
        mass = get("object/mass")
        seed = get("object/seed")
        name = get("object/name")
        family = get("object/family")
        return ObjectRecord(
            object_file=_text(f["object/file"][()]),
            object_scale=float(np.asarray(f["object/scale"][()]).reshape(-1)[0]),
            pair_transforms=transforms,
            force_closure=q[0],
            dexterity=q[1],
            torque=q[2],
            pair_widths=get("grasps/widths"),
            pair_contacts=get("grasps/grasp_points"),
            pair_indices=get("grasps/indices"),
            vertices=get("object/vertices"),
            faces=get("object/faces"),
            com=get("object/com"),
            mass=None if mass is None else float(mass),
            name=None if name is None else _text(name),
            family=None if family is None else _text(family),
            seed=None if seed is None else int(seed),
            T_world_object=get("object/T_world_object"),
            grasp_poses=get("single/poses"),
            grasp_widths=get("single/widths"),
            grasp_contacts=get("single/contacts"),
            grasp_normals=get("single/normals"),
            cloud_points=get("cloud/points"),
            cloud_camera=get("cloud/camera"),
            dense=_read_dense(f),
        )


def check_object_file(path: str | Path, required: tuple[str, ...] = GENERATED_KEYS, seed: int | None = None) -> None:
    """Refuse (`DatasetError`, naming the problem) an object file that is not whole and ours.

    It must open as HDF5, carry this format's name and version, hold every `required` key,
    read back every dataset in full (a short or damaged file fails here), and have been
    made with `seed` when one is given.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if _text(f.attrs.get("format", "")) != FORMAT_NAME or int(f.attrs.get("version", -1)) != FORMAT_VERSION:
                raise DatasetError(
                    f"{str(path)!r} is not a {FORMAT_NAME!r} file of version {FORMAT_VERSION} "
                    f"(format {f.attrs.get('format')!r}, version {f.attrs.get('version')!r})"
                )
            missing = [key for key in required if key not in f]
            if missing:
                raise DatasetError(f"{str(path)!r} lacks {missing}")
            f.visititems(lambda name, item: item[()] if isinstance(item, h5py.Dataset) else None)
            if seed is not None and int(np.asarray(f["object/seed"][()])) != int(seed):
                raise DatasetError(
                    f"{str(path)!r} was made with seed {int(np.asarray(f['object/seed'][()]))}, not {seed}"
                )
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as error:
        raise DatasetError(f"{str(path)!r} cannot be read in full (truncated or damaged?): {error}") from None


def write_json_atomically(path: str | Path, content: object) -> Path:
    """Write `content` as JSON to `path` under a temporary name, then rename it into place."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(content, indent=1))
    os.replace(tmp, path)
    return path


def read_json_file(path: str | Path) -> object:
    """The JSON content of `path`; `DatasetError` if it cannot be read."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetError(f"{str(path)!r} is not readable JSON: {error}") from None


def split_objects(
    names: list[str], seed: int, fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)
) -> dict[str, list[str]]:
    """Split object names into train / val / test by object (seeded, sorted within a split)."""
    names = sorted(names)
    order = np.random.default_rng(seed).permutation(len(names))
    n_val = int(round(fractions[1] * len(names)))
    n_test = int(round(fractions[2] * len(names)))
    if len(names) >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    n_train = max(len(names) - n_val - n_test, 0)
    parts = np.split(order, [n_train, n_train + n_val])
    return {split: sorted(names[i] for i in part) for split, part in zip(SPLITS, parts)}


def write_splits(root: str | Path, splits: dict[str, list[str]], extra: dict | None = None) -> Path:
    """Write DIR/splits.json: {"train": [file names], "val": [...], "test": [...], ...extra}."""
    path = Path(root) / SPLITS_FILE
    content = {split: list(splits.get(split, [])) for split in SPLITS}
    content.update(extra or {})
    return write_json_atomically(path, content)


class DatasetIndex:
    """A dataset folder: object files and their train / val / test split (DIR/splits.json).

    Without a splits.json (e.g. a folder of DA2 files) every .h5 file is in "train".
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"dataset folder {str(self.root)!r} does not exist")
        splits_path = self.root / SPLITS_FILE
        if splits_path.is_file():
            content = read_json_file(splits_path)
            if not isinstance(content, dict) or not all(isinstance(content.get(s, []), list) for s in SPLITS):
                raise DatasetError(
                    f'{str(splits_path)!r} must hold {{"train": [file names], "val": [...], "test": [...]}}'
                )
            self.splits = {split: [str(n) for n in content.get(split, [])] for split in SPLITS}
        else:
            self.splits = {"train": sorted(p.name for p in self.root.glob("*.h5")), "val": [], "test": []}

    def files(self, split: str = "train") -> list[Path]:
        """Paths of the split's object files that exist."""
        if split not in SPLITS:
            raise DatasetError(f"split {split!r} does not exist. Available splits: {list(SPLITS)}")
        return [self.root / name for name in self.splits[split] if (self.root / name).is_file()]

    def require(self, split: str = "train") -> list[Path]:
        """The split's object files; `DatasetError` saying why when there are none."""
        files = self.files(split)
        if files:
            return files
        listed = len(self.splits.get(split, []))
        if not any(self.root.glob("*.h5")):
            why = "holds no object files (.h5)"
        elif listed:
            why = f"lists {listed} {split} object(s) in {SPLITS_FILE}, none of which exists"
        else:
            why = f"has no {split} objects in its {SPLITS_FILE}"
        raise DatasetError(
            f"dataset folder {str(self.root)!r} {why}; make one with `cell dataset --out DIR --objects N`"
        )

    def __len__(self) -> int:
        return sum(len(self.files(s)) for s in SPLITS)

    def read(self, split: str, index: int) -> ObjectRecord:
        files = self.files(split)
        if not 0 <= index < len(files):
            raise DatasetError(f"split {split!r} has {len(files)} objects; index {index} is out of range")
        return read_object_file(files[index])
