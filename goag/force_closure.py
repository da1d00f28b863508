"""Force-closure test of a set of contact points (paper: "Contact Points Force-Closure Estimation").

The planner groups the predicted contacts by the link expected to reach them, keeps one barycentre per
link projected onto the object surface (:func:`link_barycentres`), and accepts the prediction only if
these discrete contacts can resist every external wrench (:func:`is_force_closure`).

Model (Coulomb friction, point contacts, no gravity):

* Contact ``i`` at ``p_i`` with **outward** object normal ``n_i`` receives forces in the cone
  ``{f : <f, -n_i> >= ||f - <f, -n_i>(-n_i)|| / mu}``, linearised by ``E`` unit edges
  ``f_ij = (-n_i + mu (cos t_j u_i + sin t_j v_i)) / sqrt(1 + mu^2)``, ``t_j = 2 pi j / E``
  (``u_i, v_i`` an orthonormal tangent basis). The edges lie on the cone, so the pyramid is inscribed
  (conservative).
* Edge ``f_ij`` produces the wrench ``w_ij = [f_ij, (p_i - c) x f_ij / rho]`` about the reference point
  ``c``; ``rho`` [m] turns torques [N m] into forces [N] so that both halves are comparable.
* The grasp wrench space is ``conv{w_ij}`` (paper Eq. ``d = sum_i G_i f_i``). The grasp is in force
  closure iff the origin lies strictly inside it. The margin is the epsilon quality (Ferrari-Canny
  L1): the radius of the largest wrench ball around the origin inside the hull,
  ``min_facets -b_f`` for the normalised facet equations ``a_f . w + b_f <= 0`` (``||a_f|| = 1``).

Force closure does not depend on ``c`` or ``rho`` (both act on wrench space by an invertible linear
map); the margin does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Union

import numpy as np
from jaxtyping import Float, Int
from scipy.optimize import nnls
from scipy.spatial import ConvexHull, KDTree, QhullError

if TYPE_CHECKING:
    import torch

    ArrayLike = Union[np.ndarray, torch.Tensor]
else:
    ArrayLike = np.ndarray

__all__ = [
    "ForceClosureResult",
    "FrictionConfig",
    "contact_wrenches",
    "force_closure_batch",
    "friction_cone_edges",
    "is_force_closure",
    "link_barycentres",
]

_WRENCH_DIM = 6
_OUTSIDE_TOLERANCE = 1e-8
"""Distance of the origin to the wrench hull [wrench units] above which it is outside for sure
(far below ``FrictionConfig.tolerance``); closer sets go to Qhull for the exact margin."""


@dataclass(frozen=True)
class FrictionConfig:
    """Friction model and numerical tolerances of the force-closure test."""

    mu: float = 0.3
    """Coulomb friction coefficient. The paper uses 0.3; the authors' public release uses 0.5."""

    num_edges: int = 8
    """Edges E of the pyramid that linearises each friction cone (8 in the release)."""

    torque_scale: float | None = None
    """Characteristic length rho [m] that divides torques. ``None``: the largest distance of a contact
    from the reference point, max_i ||p_i - c||, i.e. about the object's radius for a grasp around it;
    this makes the margin independent of the object's scale."""

    torsional_friction: float = 0.0
    """Soft-finger torsional friction coefficient [m]: each contact can also resist a moment about its
    normal up to ``torsional_friction * f_normal``. 0 (default, the paper's model) is a hard point
    contact; with point contacts two antipodal contacts can never resist a torque about the line
    joining them, so a two-contact pinch is never in force closure unless this is > 0."""

    tolerance: float = 1e-6
    """"Strictly inside": the margin must exceed this value (wrench units [N], torques scaled by rho)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mu) and self.mu >= 0.0):
            raise ValueError(f"mu must be finite and >= 0, got {self.mu}")
        if self.num_edges < 3:
            raise ValueError(f"num_edges must be >= 3, got {self.num_edges}")
        if self.torque_scale is not None and not (
            math.isfinite(self.torque_scale) and self.torque_scale > 0.0
        ):
            raise ValueError(f"torque_scale must be None or > 0 [m], got {self.torque_scale}")
        if not (math.isfinite(self.torsional_friction) and self.torsional_friction >= 0.0):
            raise ValueError(f"torsional_friction must be finite and >= 0 [m], got {self.torsional_friction}")
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise ValueError(f"tolerance must be finite and >= 0, got {self.tolerance}")


class ForceClosureResult(NamedTuple):
    """Outcome of one force-closure test."""

    passed: bool
    """The origin is strictly inside the grasp wrench space (``margin > tolerance``)."""
    margin: float
    """Signed distance of the origin to the boundary of the grasp wrench space, > 0 inside (the
    epsilon quality), -distance to the hull outside, 0 on it; ``-inf`` without contacts."""
    num_contacts: int
    """Number K of contacts tested."""


def _as_numpy(x: ArrayLike | Sequence[float], name: str) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()  # type: ignore[union-attr]
    arr = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _check_points_normals(points: ArrayLike, normals: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    p = _as_numpy(points, "points")
    n = _as_numpy(normals, "normals")
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (K, 3), got {p.shape}")
    if n.shape != p.shape:
        raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
    return p, _unit_normals(n)


def _unit_normals(n: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("normals must be non-zero")
    return n / norm


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents ``u, v`` (K,3) of unit normals ``n`` (K,3), with ``u x v = n``."""
    helper = np.zeros_like(n)
    use_x = np.abs(n[:, 0]) < 0.9
    helper[use_x, 0] = 1.0
    helper[~use_x, 1] = 1.0
    u = np.cross(helper, n)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(n, u)
    return u, v


def friction_cone_edges(
    normals: Float[ArrayLike, "K 3"], mu: float, num_edges: int
) -> Float[np.ndarray, "K E 3"]:
    """Unit primitive forces on the edges of each contact's friction cone.

    Args:
        normals: (K, 3) **outward** object normals at the contacts (need not be unit). The finger
            pushes into the object, so the cone axis is ``-n``.
        mu: Coulomb friction coefficient (>= 0).
        num_edges: E (>= 3) edges per cone.

    Returns:
        (K, E, 3) unit forces ``f_kj = (-n_k + mu (cos t_j u_k + sin t_j v_k)) / sqrt(1 + mu^2)`` with
        ``t_j = 2 pi j / E``; each makes the angle ``atan(mu)`` with ``-n_k``.
    """
    n = _as_numpy(normals, "normals")
    if n.ndim != 2 or n.shape[1] != 3:
        raise ValueError(f"normals must have shape (K, 3), got {n.shape}")
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu must be finite and >= 0, got {mu}")
    if num_edges < 3:
        raise ValueError(f"num_edges must be >= 3, got {num_edges}")
    n = _unit_normals(n)
    u, v = _tangent_basis(n)
    t = 2.0 * np.pi * np.arange(num_edges) / num_edges
    tangential = np.cos(t)[None, :, None] * u[:, None, :] + np.sin(t)[None, :, None] * v[:, None, :]
    return (-n[:, None, :] + mu * tangential) / math.sqrt(1.0 + mu * mu)


def _torque_scale(p: np.ndarray, c: np.ndarray, cfg: FrictionConfig) -> float:
    if cfg.torque_scale is not None:
        return cfg.torque_scale
    radius = float(np.max(np.linalg.norm(p - c, axis=-1))) if len(p) else 0.0
    return radius if radius > 1e-9 else 1.0


def _reference_point(p: np.ndarray, center: ArrayLike | Sequence[float] | None) -> np.ndarray:
    if center is None:
        return p.mean(axis=0) if len(p) else np.zeros(3)
    c = _as_numpy(center, "center")
    if c.shape != (3,):
        raise ValueError(f"center must have shape (3,), got {c.shape}")
    return c


def contact_wrenches(
    points: Float[ArrayLike, "K 3"],
    normals: Float[ArrayLike, "K 3"],
    center: Float[ArrayLike, " 3"] | Sequence[float] | None = None,
    cfg: FrictionConfig = FrictionConfig(),
) -> Float[np.ndarray, "W 6"]:
    """Primitive wrenches of the friction-cone edges of every contact.

    Args:
        points: (K, 3) contact positions [m], any frame (the planner uses the palm frame).
        normals: (K, 3) outward object normals at the contacts, same frame.
        center: (3,) reference point ``c`` of the torques [m]; ``None``: the contacts' mean.
        cfg: friction model.

    Returns:
        (W, 6) wrenches ``[f, (p - c) x f / rho]`` with ``f`` from :func:`friction_cone_edges` and
        ``rho`` the torque scale of ``cfg``. Rows are contact-major: W = K E, row ``k E + j`` is edge
        ``j`` of contact ``k``. With ``cfg.torsional_friction = g > 0`` (soft finger) every edge gives
        two rows, ``[f, ((p - c) x f +- g <f, -n> (-n)) / rho]``, so W = 2 K E and row
        ``(k E + j) 2 + s`` has sign ``+`` for ``s = 0``.
    """
    p, n = _check_points_normals(points, normals)
    c = _reference_point(p, center)
    rho = _torque_scale(p, c, cfg)
    f = friction_cone_edges(n, cfg.mu, cfg.num_edges)  # (K, E, 3)
    torque = np.cross((p - c)[:, None, :], f)  # (K, E, 3)
    if cfg.torsional_friction > 0.0:
        axis = -n[:, None, :]
        normal_force = np.sum(f * axis, axis=-1, keepdims=True)  # (K, E, 1)
        spin = cfg.torsional_friction * normal_force * axis
        torque = np.stack([torque + spin, torque - spin], axis=2)  # (K, E, 2, 3)
        f = np.broadcast_to(f[:, :, None, :], torque.shape)
    return np.concatenate([f, torque / rho], axis=-1).reshape(-1, _WRENCH_DIM)


def _distance_to_hull(w: np.ndarray) -> float:
    """Euclidean distance of the origin to ``conv(w)`` for (W, 6) points ``w``.

    Minimum-norm point ``min ||w^T l||`` over ``l >= 0, sum l = 1``, solved as a non-negative least
    squares problem in which a heavily weighted row enforces ``sum l = 1``.
    """
    weight = 1e3 * max(1.0, float(np.abs(w).max()))
    a = np.vstack([w.T, np.full((1, len(w)), weight)])
    b = np.zeros(len(a))
    b[-1] = weight
    lam, _ = nnls(a, b, maxiter=50 * len(w))
    total = float(lam.sum())
    if total <= 0.0:
        return float(np.min(np.linalg.norm(w, axis=-1)))
    return float(np.linalg.norm(w.T @ (lam / total)))


def is_force_closure(
    points: Float[ArrayLike, "K 3"],
    normals: Float[ArrayLike, "K 3"],
    center: Float[ArrayLike, " 3"] | Sequence[float] | None = None,
    cfg: FrictionConfig = FrictionConfig(),
) -> ForceClosureResult:
    """Whether unit contact forces at ``points`` can resist every wrench (origin strictly inside the hull).

    Args:
        points: (K, 3) contact positions [m] (e.g. the per-link barycentres of :func:`link_barycentres`).
        normals: (K, 3) outward object normals at the contacts.
        center: (3,) torque reference point [m] (the object's centre is a good choice); ``None``: the
            contacts' mean. Only the margin depends on it.
        cfg: friction model and tolerance.

    Returns:
        :class:`ForceClosureResult`. With ``w`` the (W, 6) wrenches of :func:`contact_wrenches`:

        * fewer than 7 wrenches, or ``sigma_6(w) <= tolerance`` (the wrenches do not span R^6; the
          hull's extent along the weakest direction is at most ``sigma_6``, so the margin could not
          exceed the tolerance anyway): not in force closure, without building a hull;
        * else the 6-D hull is built by Qhull (no joggle: joggling perturbs the very points whose
          degeneracy decides the answer; a Qhull precision error on a set that passed the rank test
          counts as not in force closure). Inside iff every normalised facet offset ``b_f < -tolerance``;
          ``margin = min_f -b_f``.

        Outside the hull (or for a flat hull) ``margin = -dist(0, conv(w))``.

    Example (two antipodal contacts on a box can never resist a torque about the line joining them)::

        >>> is_force_closure([[0.05, 0, 0], [-0.05, 0, 0]], [[1, 0, 0], [-1, 0, 0]]).passed
        False
    """
    p, n = _check_points_normals(points, normals)
    num_contacts = len(p)
    if num_contacts == 0:
        return ForceClosureResult(False, -math.inf, 0)
    w = contact_wrenches(p, n, center, cfg)
    if len(w) <= _WRENCH_DIM or np.linalg.svd(w, compute_uv=False)[-1] <= cfg.tolerance:
        return ForceClosureResult(False, -_distance_to_hull(w), num_contacts)
    # Most predicted contact sets leave the origin outside: one small least-squares problem says so
    # (and gives the margin) without building the 6-D hull, which costs 10-100 times more.
    outside = _distance_to_hull(w)
    if outside > _OUTSIDE_TOLERANCE:
        return ForceClosureResult(False, -outside, num_contacts)
    try:
        hull = ConvexHull(w)
    except QhullError:
        return ForceClosureResult(False, -_distance_to_hull(w), num_contacts)
    offsets = hull.equations[:, -1]
    if np.all(offsets <= 0.0):
        margin = float(np.min(-offsets))
        return ForceClosureResult(margin > cfg.tolerance, margin, num_contacts)
    return ForceClosureResult(False, -_distance_to_hull(w), num_contacts)


def force_closure_batch(
    contacts: Sequence[tuple[Float[ArrayLike, "K 3"], Float[ArrayLike, "K 3"]]],
    centers: Sequence[Float[ArrayLike, " 3"] | None] | None = None,
    cfg: FrictionConfig = FrictionConfig(),
) -> list[ForceClosureResult]:
    """:func:`is_force_closure` on B contact sets whose K may differ.

    Args:
        contacts: B pairs ``(points (K_b, 3), normals (K_b, 3))``.
        centers: B torque reference points (3,) or ``None`` each; ``None``: every set uses its mean.
        cfg: friction model shared by all sets.

    Returns:
        B results, in order. (Qhull is sequential; this is a loop, kept for a single call site.)
    """
    if centers is not None and len(centers) != len(contacts):
        raise ValueError(f"centers has {len(centers)} entries for {len(contacts)} contact sets")
    return [
        is_force_closure(points, normals, None if centers is None else centers[b], cfg)
        for b, (points, normals) in enumerate(contacts)
    ]


def link_barycentres(
    contact_points: Float[ArrayLike, "K 3"],
    link_labels: Int[ArrayLike, " K"],
    surface_points: Float[ArrayLike, "P 3"],
    surface_normals: Float[ArrayLike, "P 3"],
    surface_tree: KDTree | None = None,
) -> tuple[Float[np.ndarray, "L 3"], Float[np.ndarray, "L 3"], Int[np.ndarray, " L"]]:
    """One contact per link: the barycentre of the link's contacts, snapped to the object surface.

    For every link label ``l >= 0`` present, ``b_l = mean{x_k : label_k = l}`` is replaced by the
    nearest surface sample ``s_j`` (Euclidean), whose outward normal ``n_j`` becomes the contact normal.
    Contacts labelled < 0 (no link, as in the training batches) are ignored.

    Args:
        contact_points: (K, 3) predicted contacts [m] (e.g. the selected basis points).
        link_labels: (K,) integer link index of each contact.
        surface_points: (P, 3) object surface samples [m], same frame.
        surface_normals: (P, 3) outward unit normals of the samples.
        surface_tree: a ``scipy.spatial.KDTree`` of ``surface_points`` (e.g. built once per object
            and reused for many calls): the same nearest samples, found without comparing every
            barycentre with every sample; the surface arrays are then trusted as given.

    Returns:
        ``(points (L', 3), normals (L', 3), links (L',))`` for the L' distinct labels, sorted by label;
        normals are unit length. Empty (0, 3)/(0,) arrays when no contact has a label >= 0.
    """
    x = _as_numpy(contact_points, "contact_points")
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"contact_points must have shape (K, 3), got {x.shape}")
    labels_in = link_labels.detach().cpu().numpy() if hasattr(link_labels, "detach") else link_labels  # type: ignore[union-attr]
    labels = np.asarray(labels_in)
    if labels.shape != (len(x),):
        raise ValueError(f"link_labels must have shape ({len(x)},), got {labels.shape}")
    if labels.size and not np.issubdtype(labels.dtype, np.integer):
        if not np.all(np.isfinite(labels)) or not np.all(labels == np.round(labels)):
            raise ValueError("link_labels must be integers")
    labels = labels.astype(np.int64)

    keep = labels >= 0
    links, inverse = np.unique(labels[keep], return_inverse=True)
    if len(links) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    sums = np.zeros((len(links), 3))
    np.add.at(sums, inverse, x[keep])
    counts = np.bincount(inverse, minlength=len(links))[:, None]
    barycentres = sums / counts
    if surface_tree is not None:
        nearest = np.asarray(surface_tree.query(barycentres)[1])
        points = np.asarray(surface_points, dtype=np.float64)[nearest]
        return points, _unit_normals(np.asarray(surface_normals, dtype=np.float64)[nearest]), links
    s, sn = _check_points_normals(surface_points, surface_normals)
    if len(s) == 0:
        raise ValueError("surface_points is empty")
    sq_dist = np.sum((barycentres[:, None, :] - s[None, :, :]) ** 2, axis=-1)  # (L', P)
    nearest = np.argmin(sq_dist, axis=1)
    return s[nearest].copy(), sn[nearest].copy(), links
