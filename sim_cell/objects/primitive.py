"""One solid part of an object: a box, a cylinder, a convex piece, or a closed non-convex mesh.

Generated objects are unions of boxes and cylinders, so MuJoCo and FCL collide against
the exact shapes rather than a triangulated approximation. Imported meshes are made of
convex pieces (`kind = "convex"`, collided exactly) or, on request, closed non-convex
meshes that MuJoCo collides through their signed distance field (`kind = "sdf"`:
`<geom type="sdf" mesh=...>`, MuJoCo >= 3.3.5), so no hull bridges a concavity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from sim_cell.errors import ObjectError
from spatial import pose

KINDS = ("box", "cylinder", "convex", "sdf")
CYLINDER_SECTIONS = 48  # polygon sides of a cylinder's triangle mesh (volume error 0.3 %)


def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) unit quaternion of a rotation matrix (MuJoCo's order)."""
    q = trimesh.transformations.quaternion_from_matrix(R)  # (w, x, y, z)
    return q if q[0] >= 0 else -q


def _axis_rotation(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector `axis`."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True, eq=False)
class Primitive:
    """A solid part in the object frame.

    kind: "box" | "cylinder" | "convex" | "sdf".
    size: box: (3,) full extents along the part's x, y, z [m]; cylinder: (radius, length) [m],
        axis along the part's z; convex, sdf: empty.
    T_object_part: (4, 4) pose of the part's centre in the object frame.
    vertices: convex: (V, 3) hull vertices; sdf: (V, 3) mesh vertices; in the part frame [m].
    faces: sdf only: (F, 3) vertex indices of the closed, outward-wound mesh.
    """

    kind: str
    size: np.ndarray
    T_object_part: np.ndarray
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ObjectError(f"primitive kind {self.kind!r} is unknown. Allowed kinds: {list(KINDS)}")
        size = np.asarray(self.size, dtype=np.float64).reshape(-1)
        expected = {"box": 3, "cylinder": 2, "convex": 0, "sdf": 0}[self.kind]
        if size.shape != (expected,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ObjectError(f"a {self.kind} needs {expected} positive sizes [m], got {size.tolist()}")
        if self.kind in ("convex", "sdf"):
            vertices = np.asarray(self.vertices, dtype=np.float64) if self.vertices is not None else np.zeros((0, 3))
            if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 4:
                raise ObjectError(f"a {self.kind} piece needs at least 4 vertices (V, 3), got shape {vertices.shape}")
            object.__setattr__(self, "vertices", vertices)
        if self.kind == "sdf":
            faces = np.asarray(self.faces, dtype=np.int64) if self.faces is not None else np.zeros((0, 3), np.int64)
            if (
                faces.ndim != 2
                or faces.shape[1] != 3
                or len(faces) < 4
                or faces.min() < 0
                or faces.max() >= len(vertices)
            ):
                raise ObjectError(
                    f"an sdf piece needs at least 4 faces (F, 3) indexing its vertices, got shape {faces.shape}"
                )
            object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "T_object_part", np.asarray(self.T_object_part, dtype=np.float64))

    # ----------------------------------------------------------------- constructors
    @staticmethod
    def box(
        extents: tuple[float, float, float], centre: tuple[float, float, float], R: np.ndarray | None = None
    ) -> Primitive:
        """A box of full `extents` [m] centred at `centre`, rotated by `R` (object frame)."""
        return Primitive("box", np.asarray(extents, float), pose(R, centre))

    @staticmethod
    def box_between(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> Primitive:
        """An axis-aligned box spanning the corners `lo` and `hi` [m] (object frame)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return Primitive("box", np.abs(hi - lo), pose(translation=(lo + hi) / 2))

    @staticmethod
    def cylinder(
        radius: float, length: float, centre: tuple[float, float, float], axis: tuple[float, float, float] = (0, 0, 1)
    ) -> Primitive:
        """A cylinder of `radius` and `length` [m] centred at `centre`, its axis along `axis`."""
        return Primitive("cylinder", np.array([radius, length]), pose(_axis_rotation(np.asarray(axis, float)), centre))

    @staticmethod
    def cylinder_between(p0: np.ndarray, p1: np.ndarray, radius: float) -> Primitive:
        """A cylinder of `radius` [m] whose axis runs from point `p0` to `p1` (object frame)."""
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        return Primitive.cylinder(radius, float(np.linalg.norm(p1 - p0)), (p0 + p1) / 2, p1 - p0)

    @staticmethod
    def convex(mesh: trimesh.Trimesh) -> Primitive:
        """A convex piece from the hull of `mesh` (object frame); its part frame is at its centroid."""
        hull = mesh.convex_hull
        centre = hull.vertices.mean(axis=0)
        return Primitive("convex", np.zeros(0), pose(translation=centre), vertices=hull.vertices - centre)

    @staticmethod
    def sdf(mesh: trimesh.Trimesh) -> Primitive:
        """A closed non-convex piece from `mesh` (object frame, watertight, outward); part frame at its centroid."""
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        centre = vertices.mean(axis=0)
        return Primitive(
            "sdf", np.zeros(0), pose(translation=centre), vertices=vertices - centre, faces=np.asarray(mesh.faces)
        )

    # ------------------------------------------------------------------- geometry
    def moved(self, T_new_object: np.ndarray) -> Primitive:
        """The same part expressed in another frame: T_new_part = T_new_object @ T_object_part."""
        return Primitive(self.kind, self.size, T_new_object @ self.T_object_part, self.vertices, self.faces)

    def to_mesh(self) -> trimesh.Trimesh:
        """Watertight triangle mesh of the part in the object frame."""
        if self.kind == "box":
            mesh = trimesh.creation.box(extents=self.size)
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=self.size[0], height=self.size[1], sections=CYLINDER_SECTIONS)
        elif self.kind == "convex":
            mesh = trimesh.Trimesh(self.vertices).convex_hull
        else:
            mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        mesh.apply_transform(self.T_object_part)
        return mesh

    def mjcf_geom(
        self, name: str, T_body_object: np.ndarray | None = None, attributes: str = "", mesh_asset: str | None = None
    ) -> str:
        """A MuJoCo `<geom>` for this part, placed in a body whose frame is `T_body_object`.

        Convex and sdf pieces refer to the mesh asset `mesh_asset` (default `name`; see `mjcf_asset`).
        """
        T = self.T_object_part if T_body_object is None else T_body_object @ self.T_object_part
        pos = " ".join(f"{v:.9g}" for v in T[:3, 3])
        quat = " ".join(f"{v:.9g}" for v in rotation_to_quat(T[:3, :3]))
        if self.kind == "box":
            shape = f'type="box" size="{" ".join(f"{v / 2:.9g}" for v in self.size)}"'
        elif self.kind == "cylinder":
            shape = f'type="cylinder" size="{self.size[0]:.9g} {self.size[1] / 2:.9g}"'
        elif self.kind == "convex":
            shape = f'type="mesh" mesh="{mesh_asset or name}"'
        else:
            shape = f'type="sdf" mesh="{mesh_asset or name}"'
        extra = f" {attributes.strip()}" if attributes.strip() else ""
        return f'<geom name="{name}" {shape} pos="{pos}" quat="{quat}"{extra}/>'

    def mjcf_asset(self, name: str) -> str:
        """The `<mesh>` asset a convex or sdf piece needs (inline vertices, and faces for sdf); "" otherwise."""
        if self.kind not in ("convex", "sdf"):
            return ""
        vertex = " ".join(f"{v:.9g}" for v in self.vertices.reshape(-1))
        if self.kind == "convex":
            return f'<mesh name="{name}" vertex="{vertex}"/>'
        face = " ".join(str(int(i)) for i in self.faces.reshape(-1))
        return f'<mesh name="{name}" vertex="{vertex}" face="{face}"/>'
