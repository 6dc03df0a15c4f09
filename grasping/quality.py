"""Bimanual grasp quality in the spirit of DA2 (Zhai et al. 2022), vectorised over pairs.

A pair is four point contacts with Coulomb friction: (P, 4, 3) points [m] and outward
surface normals, ordered (grasp 1 left, grasp 1 right, grasp 2 left, grasp 2 right), in
one frame together with the centre of mass `com` and the gravity direction. Each metric
lies in [0, 1]; `bimanual_quality` combines them as DA2 does: 0.5 FC + 0.4 Dex + 0.1 Torque.

Torques are taken about the centre of mass and divided by a length `torque_scale` [m]
(by default each pair's largest contact distance from the com; the Pair Matcher and the
dataset use the object's radius about its com, one scale per object), so that wrench
coordinates are unit-free and the metrics do not change with the object's size. Unlike
DA2, the friction coefficient is a parameter (default mu = 0.5: rubber pads on wood,
plastic or cardboard).

Where this differs from DA2's published definitions and code, and why:

- Force closure. DA2 filters pairs with the differentiable force-closure energy of Liu et
  al. (smallest eigenvalues of G G^T above eps, and the normal forces summing to no net
  wrench) and stores a score derived from it; its filter keeps `loss < 0.01 ? loss : 0`
  and multiplies, which zeroes exactly the well-conditioned (loss = 0) pairs, and its
  friction-cone term is commented out. Here force closure is the classic test it means:
  the origin must lie inside the grasp wrench space spanned by the four friction cones
  (circular cones, whose support is exact in closed form, rather than 8-edge
  linearisations), and its score is that wrench space's inscribed radius
  (Ferrari-Canny epsilon) relative to a reference pair (below). Each gripper squeezes
  along its closing axis, so in addition each gripper's contact line must lie in both of
  its contacts' friction cones (antipodality); a pair that fails it scores 0.
- Epsilon is evaluated over a direction set instead of from a convex hull (qhull per
  pair is far too slow for 10^5 pairs, and unreliable on these nearly flat hulls): in
  both signs, the eigenvectors of the pair's G G^T about the contacts' centroid (forces
  and torques along the principal axes of the contact spread; they turn with the pair,
  so the score does not depend on the frame) and the torque about each gripper's contact
  line (the one wrench two point contacts cannot resist). This is an upper bound on the
  true epsilon; checked against qhull on 16-edge cones it is within about 5-20 % on
  object pairs, and exact in the degenerate case that matters: four contacts on one
  line leave a direction with zero support, so the score is 0.
- Normalisation. Epsilon and the isotropy below are divided by those of a reference
  pair (`_ideal_pairs`): the best two 2F-140s can do on an object of this torque scale,
  far apart at +-scale, perpendicular closing axes, contacts a full stroke apart; the
  ratio is clipped to 1. (Against an ideal four-contact grasp with contacts spread over
  the whole object, every parallel-jaw pair would score ~0.01-0.1, since two point-contact
  grippers resist a twist about the line between them only through their finger
  separation; DA2 does not state its normalisation.)
- Dexterity. DA2 takes the smallest singular value of G_v = (G G^T)^-1 G (G with torque
  rows in metres about the mesh origin), i.e. 1 / sigma_max(G), which depends on units
  and on where the mesh origin happens to be. Here it is the isotropy of the same
  velocity-manipulability map, sigma_min(G) / sigma_max(G) (= that of G_v), with G
  torque-scaled and taken about the contacts' centroid, so that it measures the grasp
  itself rather than where a frame origin happens to be (and G G^T becomes
  block-diagonal, a 3 x 3 eigenproblem), relative to the reference pair: 1 for a pair
  as well-conditioned as the reference, 0 when some motion cannot be produced (contacts
  on one line).
- Torque. DA2's code takes the eigenvectors of G_v G_v^T by row (`v[i, argmin, :]`),
  whereas numpy returns them as columns, so its "Torque_optimization" reads a mixture of
  eigenvector components; and what it means (the best-resisted wrench's force part
  aligned with gravity) ignores where the com is. Here torque balance measures the
  gravity torque the pair must carry, as the issue defines it: with m the midpoint of the
  two grasp centres and r the distance of the com from the vertical line through m,
  Torque = 1 - min(1, r / h), h being half the horizontal span between the grasp
  centres. A pair symmetric about the com scores 1; at r = h one gripper carries the
  whole weight (the score is twice the smaller gripper's share for an offset along the
  line between them).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from grasping.errors import GraspingError
from robots import robotiq_2f140 as gripper

DEFAULT_FRICTION = 0.5
WEIGHTS = (0.5, 0.4, 0.1)  # DA2: force closure, dexterity, torque


class PairQuality(NamedTuple):
    """Quality of P bimanual pairs, each (P,) in [0, 1]."""

    force_closure: np.ndarray
    dexterity: np.ndarray
    torque: np.ndarray
    quality: np.ndarray


def _check_contacts(contacts: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    contacts = np.asarray(contacts, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if contacts.ndim != 3 or contacts.shape[1:] != (4, 3) or normals.shape != contacts.shape:
        raise GraspingError(
            f"pair contacts and normals must both be (P, 4, 3), got {contacts.shape} and {normals.shape}"
        )
    if not (np.all(np.isfinite(contacts)) and np.all(np.isfinite(normals))):
        raise GraspingError("pair contacts or normals contain NaN or infinite values")
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    if np.any(length < 1e-9):
        raise GraspingError("a contact normal has zero length")
    return contacts, normals / length


def _torque_scale(contacts: np.ndarray, com: np.ndarray, torque_scale: float | np.ndarray | None) -> np.ndarray:
    if torque_scale is None:
        scale = np.linalg.norm(contacts - com, axis=-1).max(axis=1)
    else:
        scale = np.broadcast_to(np.asarray(torque_scale, dtype=np.float64), contacts.shape[:1])
    return np.maximum(scale, 1e-6)


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def grasp_matrix(contacts: np.ndarray, com: np.ndarray, torque_scale: np.ndarray) -> np.ndarray:
    """Grasp matrix of point contacts, (P, 6, 12): wrench on the object [f; (r x f)/scale].

    Columns 3i..3i+2 map contact i's force (3,) to the wrench about the com.
    """
    r = (contacts - com) / torque_scale[:, None, None]  # (P, 4, 3)
    top = np.broadcast_to(np.eye(3), r.shape[:2] + (3, 3))
    G = np.concatenate([top, _skew(r)], axis=2)  # (P, 4, 6, 3)
    return np.transpose(G, (0, 2, 1, 3)).reshape(len(r), 6, 12)


def antipodal(contacts: np.ndarray, normals: np.ndarray, friction: float = DEFAULT_FRICTION) -> np.ndarray:
    """(P,) bool: both grippers' contact lines lie inside both their contacts' friction cones."""
    contacts, normals = _check_contacts(contacts, normals)
    cos_limit = np.cos(np.arctan(friction))
    ok = np.ones(len(contacts), bool)
    for a, b in ((0, 1), (2, 3)):
        line = contacts[:, b] - contacts[:, a]
        length = np.linalg.norm(line, axis=-1)
        line = line / np.maximum(length, 1e-12)[:, None]
        # the finger at a pushes along +line into the object, the one at b along -line
        ok &= length > 1e-6
        ok &= np.einsum("pi,pi->p", line, -normals[:, a]) >= cos_limit
        ok &= np.einsum("pi,pi->p", -line, -normals[:, b]) >= cos_limit
    return ok


def _epsilon(
    contacts: np.ndarray, inward: np.ndarray, com: np.ndarray, scale: np.ndarray, friction: float, axes: np.ndarray
) -> np.ndarray:
    """Inscribed radius of the grasp wrench space over the direction set, (P,).

    Directions, both signs of each: the eigenvectors of G G^T about the contacts'
    centroid, i.e. forces and torques (about the centroid) along the principal axes
    `axes` (P, 3, 3) (columns) of the contact spread, which turn with the pair so that
    the score does not depend on the frame; and the torque about each gripper's contact
    line (the one wrench two point contacts cannot resist, where the wrench space is
    thinnest).

    The support of contact i's friction cone (unit forces, torque about the com divided
    by `scale`) along a wrench direction u = (u_f, u_t) is the best a force f in the cone
    can do against a_i = u_f + u_t x r_i:  (a_i . n_i + mu |a_i - (a_i . n_i) n_i|) / sqrt(1 + mu^2),
    exact for the circular cone (a linearised cone's edges lie on it).
    """
    r = (contacts - com) / scale[:, None, None]  # (P, 4, 3)
    v = np.swapaxes(axes, 1, 2)  # (P, 3, 3) rows
    # A torque about the centroid c is, about the com, the covector (delta x v, v), delta = c - com.
    delta = r.mean(axis=1, keepdims=True)
    torque_dirs = np.concatenate([_cross(delta, v), v], axis=2)
    torque_dirs /= np.linalg.norm(torque_dirs, axis=2, keepdims=True)
    directions = [np.concatenate([v, np.zeros_like(v)], axis=2), torque_dirs]
    for i, j in ((0, 1), (2, 3)):
        d = r[:, j] - r[:, i]
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        f_part = -_cross(d, r[:, i])  # a pure rotation about the line through r_i along d
        u = np.concatenate([f_part, d], axis=1)
        directions.append((u / np.linalg.norm(u, axis=1, keepdims=True))[:, None, :])
    U = np.concatenate(directions, axis=1)  # (P, 8, 6)
    uf, ut = U[..., :3], U[..., 3:]
    rT = np.swapaxes(r, 1, 2)  # (P, 3, 4)
    # a = uf + ut x r_i, evaluated through (P, 8, 4) products only:
    # a . n = u . (n, r x n);  |a|^2 = |uf|^2 + 2 r . (uf x ut) + |ut|^2 |r|^2 - (ut . r)^2
    wrench_n = np.concatenate([inward, _cross(r, inward)], axis=2)  # (P, 4, 6)
    a_n = U @ np.swapaxes(wrench_n, 1, 2)
    ut_r = ut @ rT
    a_sq = (
        _dot3(uf, uf)[..., None]
        + 2.0 * (_cross(uf, ut) @ rT)
        + _dot3(ut, ut)[..., None] * _dot3(r, r)[:, None, :]
        - ut_r * ut_r
    )
    a_perp = friction * np.sqrt(np.maximum(a_sq - a_n * a_n, 0.0))
    support = np.minimum(_max4(a_n + a_perp), _max4(a_perp - a_n))  # (P, 8): both signs
    return support.min(axis=1) / np.sqrt(1.0 + friction**2)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over a last axis of length 3 (numpy reduces short trailing axes slowly)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _max4(x: np.ndarray) -> np.ndarray:
    """Maximum over a last axis of length 4 (one per contact)."""
    return np.maximum(np.maximum(x[..., 0], x[..., 1]), np.maximum(x[..., 2], x[..., 3]))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, broadcasting (faster than np.cross on big arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _ideal_pairs(half_stroke: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference pairs (P, 4, 3) and outward normals: on an object of radius 1 about
    its com, one gripper at +x closing along y and one at -x closing along z, each with
    its contacts `half_stroke` (P,) from its centre (the best a pair of parallel grippers
    of that stroke can hold an object of that size: far apart, perpendicular axes)."""
    h = np.asarray(half_stroke, dtype=np.float64)
    one, zero = np.ones_like(h), np.zeros_like(h)
    contacts = np.stack(
        [
            np.stack([one, -h, zero], -1),
            np.stack([one, h, zero], -1),
            np.stack([-one, zero, -h], -1),
            np.stack([-one, zero, h], -1),
        ],
        axis=1,
    )
    normals = np.zeros_like(contacts)
    normals[:, 0, 1], normals[:, 1, 1], normals[:, 2, 2], normals[:, 3, 2] = -1.0, 1.0, -1.0, 1.0
    return contacts, normals


_REFERENCE_GRID = np.linspace(0.0, 1.0, 401)  # half stroke / torque scale


@lru_cache(maxsize=16)
def _reference_table(friction: float) -> tuple[np.ndarray, np.ndarray]:
    """Epsilon and dexterity of the reference pairs over `_REFERENCE_GRID`."""
    contacts, normals = _ideal_pairs(np.maximum(_REFERENCE_GRID, 1e-3))
    scale = np.ones(len(contacts))
    values, axes = _spread(contacts, scale)
    return _epsilon(contacts, -normals, np.zeros(3), scale, friction, axes), _dexterity_raw(values)


def _reference(friction: float, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference epsilon and dexterity (P,) for pairs whose torques are divided by `scale`."""
    eps, dex = _reference_table(float(friction))
    ratio = np.clip(0.5 * gripper.MAX_OPENING / scale, 0.0, 1.0)
    return np.interp(ratio, _REFERENCE_GRID, eps), np.interp(ratio, _REFERENCE_GRID, dex)


def _spread(contacts: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition of the contacts' spread about their centroid, scaled by `scale`.

    About the centroid c the grasp matrix's G G^T is block-diagonal: n I for forces and
    D = sum_i (|q_i|^2 I - q_i q_i^T), q_i = (p_i - c) / scale, for torques; so its six
    eigenvalues are n (three times) and D's, and a 3 x 3 decomposition gives them all.

    Returns:
        D's eigenvalues (P, 3) ascending and eigenvectors (P, 3, 3) as columns.
    """
    q = (contacts - contacts.mean(axis=1, keepdims=True)) / scale[:, None, None]
    D = _dot3(q, q).sum(axis=1)[:, None, None] * np.eye(3) - np.swapaxes(q, 1, 2) @ q
    return np.linalg.eigh(D)


def _force_closure(
    contacts: np.ndarray, normals: np.ndarray, com: np.ndarray, friction: float, scale: np.ndarray, axes: np.ndarray
) -> np.ndarray:
    eps = _epsilon(contacts, -normals, com, scale, friction, axes)
    score = np.clip(eps / _reference(friction, scale)[0], 0.0, 1.0)
    score[eps <= 1e-6] = 0.0
    return np.where(antipodal(contacts, normals, friction), score, 0.0)


def _dexterity_raw(spread_values: np.ndarray, n_contacts: int = 4) -> np.ndarray:
    """sigma_min / sigma_max of G from the eigenvalues of G G^T: n and D's (see `_spread`)."""
    low = np.minimum(np.clip(spread_values[:, 0], 0.0, None), n_contacts)
    high = np.maximum(spread_values[:, -1], n_contacts)
    return np.sqrt(low / high)


def _dexterity(spread_values: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.clip(_dexterity_raw(spread_values) / _reference(DEFAULT_FRICTION, scale)[1], 0.0, 1.0)


def force_closure(
    contacts: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    friction: float = DEFAULT_FRICTION,
    torque_scale: float | np.ndarray | None = None,
) -> np.ndarray:
    """Force-closure score (P,) in [0, 1]; 0 means not in force closure (see module doc).

    Args:
        contacts: (P, 4, 3) contact points [m]; normals: (P, 4, 3) outward normals.
        com: (3,) centre of mass [m], same frame.
        friction: Coulomb coefficient mu (cones of half-angle atan(mu)).
        torque_scale: [m] length dividing torques; None: each pair's largest contact radius.
    """
    contacts, normals = _check_contacts(contacts, normals)
    com = np.asarray(com, dtype=np.float64).reshape(3)
    scale = _torque_scale(contacts, com, torque_scale)
    _, axes = _spread(contacts, scale)
    return _force_closure(contacts, normals, com, friction, scale, axes)


def dexterity(contacts: np.ndarray, com: np.ndarray, torque_scale: float | np.ndarray | None = None) -> np.ndarray:
    """Isotropy sigma_min / sigma_max of the grasp matrix about the contacts' centroid, (P,) in [0, 1].

    `com` only sets the default torque scale (the largest contact distance from it).
    """
    contacts = np.asarray(contacts, dtype=np.float64)
    com = np.asarray(com, dtype=np.float64).reshape(3)
    scale = _torque_scale(contacts, com, torque_scale)
    values, _ = _spread(contacts, scale)
    return _dexterity(values, scale)


def torque_balance(contacts: np.ndarray, com: np.ndarray, gravity: np.ndarray = (0.0, 0.0, -1.0)) -> np.ndarray:
    """Gravity-torque balance of the pair about the com, (P,) in [0, 1] (see module doc).

    Args:
        contacts: (P, 4, 3) [m]; grasp centres are the midpoints of (0, 1) and (2, 3).
        com: (3,) [m]. gravity: direction of gravity in the same frame.
    """
    contacts = np.asarray(contacts, dtype=np.float64)
    g = np.asarray(gravity, dtype=np.float64).reshape(3)
    g = g / np.linalg.norm(g)
    c1 = 0.5 * (contacts[:, 0] + contacts[:, 1])
    c2 = 0.5 * (contacts[:, 2] + contacts[:, 3])

    def horizontal(v: np.ndarray) -> np.ndarray:
        return v - (v @ g)[..., None] * g

    offset = np.linalg.norm(horizontal(np.asarray(com, dtype=np.float64) - 0.5 * (c1 + c2)), axis=-1)
    half_span = 0.5 * np.linalg.norm(horizontal(c2 - c1), axis=-1)
    return 1.0 - np.minimum(1.0, offset / np.maximum(half_span, 1e-9))


def bimanual_quality(
    contacts: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
    friction: float = DEFAULT_FRICTION,
    gravity: np.ndarray = (0.0, 0.0, -1.0),
    torque_scale: float | np.ndarray | None = None,
) -> PairQuality:
    """All three DA2 metrics and the combined 0.5 FC + 0.4 Dex + 0.1 Torque, each (P,)."""
    contacts, normals = _check_contacts(contacts, normals)
    com = np.asarray(com, dtype=np.float64).reshape(3)
    scale = _torque_scale(contacts, com, torque_scale)
    values, axes = _spread(contacts, scale)  # one decomposition for both metrics
    fc = _force_closure(contacts, normals, com, friction, scale, axes)
    dex = _dexterity(values, scale)
    torque = torque_balance(contacts, com, gravity)
    w_fc, w_dex, w_torque = WEIGHTS
    return PairQuality(fc, dex, torque, w_fc * fc + w_dex * dex + w_torque * torque)
