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
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Union

import numpy as np
from jaxtyping import Float, Int
from scipy.optimize import linprog, nnls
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
    "link_barycentres_batch",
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
    return _wrench_rows(p, n, np.broadcast_to(c, p.shape), np.full(len(p), rho), cfg).reshape(-1, _WRENCH_DIM)


def _wrench_rows(
    p: np.ndarray, n: np.ndarray, c: np.ndarray, rho: np.ndarray, cfg: FrictionConfig
) -> np.ndarray:
    """(K, R, 6) wrenches of K contacts (unit normals ``n``), each with its own reference point
    ``c`` (K, 3) and torque scale ``rho`` (K,); R = E, or 2 E for soft fingers (row order of
    :func:`contact_wrenches`)."""
    f = friction_cone_edges(n, cfg.mu, cfg.num_edges)  # (K, E, 3)
    torque = np.cross((p - c)[:, None, :], f)  # (K, E, 3)
    if cfg.torsional_friction > 0.0:
        axis = -n[:, None, :]
        normal_force = np.sum(f * axis, axis=-1, keepdims=True)  # (K, E, 1)
        spin = cfg.torsional_friction * normal_force * axis
        torque = np.stack([torque + spin, torque - spin], axis=2)  # (K, E, 2, 3)
        f = np.broadcast_to(f[:, :, None, :], torque.shape)
    rows = np.concatenate([f, torque / rho.reshape((-1,) + (1,) * (torque.ndim - 1))], axis=-1)
    return rows.reshape(len(p), -1, _WRENCH_DIM)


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


def _inside_bound(w: np.ndarray, smallest: float, tolerance: float) -> float:
    """A lower bound of the origin's margin inside conv(w) for (W, 6) wrenches ``w`` whose
    smallest singular value is ``smallest``; ≤ 0 when it proves nothing.

    Any convex combination Σ λ_i w_i = e with every λ_i ≥ t > 0 bounds the margin: for any unit
    direction u, with a_i = <w_i, u> (so that ‖a‖ ≥ σ_6 = ``smallest``) and M = max_i a_i,
    Σ λ_i (M − a_i) = M − <e, u>, and every term is at least t (M − a_i) ≥ 0. If M ≤ −min_i a_i,
    the smallest a_i is ≤ −σ_6/√W and M ≥ t σ_6/√W − ‖e‖; otherwise M ≥ ‖a‖/√W ≥ σ_6/√W. So the
    support of the hull in every direction, hence the margin, is at least t σ_6/√W − ‖e‖, with t
    and e recomputed from the weights, whichever way they were found (`_bound_from_weights`).

    Two searches for such weights, the cheap one first: the analytic centre of
    {λ ≥ 0, Σ λ_i w_i = 0, Σ λ_i = 1} (`_analytic_centre`, about 0.3 ms), which lies well inside
    that polytope when it has an interior; if its bound does not exceed ``tolerance``, the linear
    programme max t s.t. Σ λ_i w_i = 0, Σ λ_i = 1, λ_i ≥ t (HiGHS, about 2 ms), the most even
    combination, whose t > 0 only if the origin is interior.
    """
    centre = _analytic_centre(w)
    if centre is not None:
        bound = _bound_from_weights(w, centre, smallest)
        if bound > tolerance:
            return bound
    count = len(w)
    cost = np.zeros(count + 1)
    cost[-1] = -1.0
    equalities = np.zeros((_WRENCH_DIM + 1, count + 1))
    equalities[:_WRENCH_DIM, :count] = w.T
    equalities[_WRENCH_DIM, :count] = 1.0
    targets = np.zeros(_WRENCH_DIM + 1)
    targets[-1] = 1.0
    evenness = np.hstack([-np.eye(count), np.ones((count, 1))])
    bounds = [(0.0, None)] * count + [(None, None)]
    solution = linprog(
        cost,
        A_ub=evenness,
        b_ub=np.zeros(count),
        A_eq=equalities,
        b_eq=targets,
        bounds=bounds,
        method="highs",
    )
    if solution.status != 0 or solution.x is None:
        return -math.inf
    return _bound_from_weights(w, solution.x[:count], smallest)


def _bound_from_weights(w: np.ndarray, weights: np.ndarray, smallest: float) -> float:
    """t σ_6/√W − ‖e‖ of `_inside_bound` for (W,) weights (clipped at 0 and normalised first)."""
    weights = np.clip(weights, 0.0, None)
    total = float(weights.sum())
    if not total > 0.0:
        return -math.inf
    weights = weights / total
    residual = float(np.linalg.norm(w.T @ weights))
    return float(weights.min()) * smallest / math.sqrt(len(w)) - residual


_CENTRE_ITERATIONS = 20
"""Newton steps of `_analytic_centre`; 10 already certified 73 of the 74 sets a 100-grasp mug run
passed (the linear programme all 74)."""


def _analytic_centre(w: np.ndarray) -> np.ndarray | None:
    """Weights λ (W,) near the analytic centre of {λ > 0, A λ = b} (A = [wᵀ; 1ᵀ], b = [0; 1]),
    the maximiser of Σ log λ_i, by Newton's method from the uniform weights with infeasible
    starts allowed (Boyd & Vandenberghe, §10.3); None when a step cannot be solved.

    With D = diag(λ²) and r = A λ − b, the Newton system of −Σ log λ_i under A λ = b reduces to
    (A D Aᵀ) ν = r + A λ and Δλ = λ − D Aᵀ ν; each step is cut to keep λ positive. The result
    need not be exact: the bound is recomputed from whatever weights come back.
    """
    count = len(w)
    A = np.vstack([w.T, np.ones((1, count))])
    b = np.zeros(_WRENCH_DIM + 1)
    b[-1] = 1.0
    lam = np.full(count, 1.0 / count)
    for _ in range(_CENTRE_ITERATIONS):
        squared, combined = lam * lam, A @ lam
        try:
            nu = np.linalg.solve((A * squared) @ A.T, 2.0 * combined - b)  # r + A λ
        except np.linalg.LinAlgError:
            return None
        step = lam - squared * (A.T @ nu)
        shrinking = step < 0.0
        scale = min(1.0, 0.99 * float(np.min(-lam[shrinking] / step[shrinking]))) if shrinking.any() else 1.0
        lam = lam + scale * step
        if not np.all(np.isfinite(lam)):
            return None
    return lam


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
    return _wrench_test(p, n, center, cfg, certify=False)


def _wrench_test(
    p: np.ndarray,
    n: np.ndarray,
    center: Float[ArrayLike, " 3"] | Sequence[float] | None,
    cfg: FrictionConfig,
    certify: bool,
) -> ForceClosureResult:
    """`is_force_closure` on checked arrays; ``certify`` lets a convex combination of the wrenches accept a set
    without its hull (`_inside_bound`), with a lower bound of its margin."""
    num_contacts = len(p)
    if num_contacts == 0:
        return ForceClosureResult(False, -math.inf, 0)
    w = contact_wrenches(p, n, center, cfg)
    if len(w) <= _WRENCH_DIM:
        return ForceClosureResult(False, -_distance_to_hull(w), num_contacts)
    smallest = float(np.linalg.svd(w, compute_uv=False)[-1])
    if smallest <= cfg.tolerance:
        return ForceClosureResult(False, -_distance_to_hull(w), num_contacts)
    # Most predicted contact sets leave the origin outside: one small least-squares problem says so
    # (and gives the margin) without building the 6-D hull, which costs 10-100 times more.
    outside = _distance_to_hull(w)
    if outside > _OUTSIDE_TOLERANCE:
        return ForceClosureResult(False, -outside, num_contacts)
    if certify:
        bound = _inside_bound(w, smallest, cfg.tolerance)
        if bound > cfg.tolerance:
            return ForceClosureResult(True, bound, num_contacts)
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
    exact_margins: bool = False,
) -> list[ForceClosureResult]:
    """:func:`is_force_closure` on B contact sets whose K may differ: the same verdicts, faster.

    Args:
        contacts: B pairs ``(points (K_b, 3), normals (K_b, 3))``.
        centers: B torque reference points (3,) or ``None`` each; ``None``: every set uses its mean.
        cfg: friction model shared by all sets.
        exact_margins: test every set with :func:`is_force_closure` itself, so that every margin is
            the exact one (for showing a few sets; the verdicts are the same either way).

    Returns:
        B results, in order. The wrenches of all sets are built at once and a separating plane is
        searched for all of them at once (:func:`_separating_planes`); a set with a plane that has
        every wrench strictly on one side cannot hold the origin, so it fails without its own test,
        and its margin is ``-`` the plane's distance from the convex hull's nearest wrench, a lower
        bound of the distance :func:`is_force_closure` reports (their verdicts are equal). The
        other sets go through :func:`is_force_closure`'s tests, except that before building a hull
        a convex combination of the wrenches may prove the origin inside by more than the tolerance
        (:func:`_inside_bound`: an analytic centre, about 0.3 ms, else a linear programme, about
        2 ms, against about 10 ms for a 6-D hull of 36 wrenches): the set passes, and its margin is
        that proof's lower bound of the exact one. A set Qhull cannot build (a precision error,
        which :func:`is_force_closure` counts as a failure) would also pass if the proof holds;
        the sets tested never showed one.
    """
    if centers is not None and len(centers) != len(contacts):
        raise ValueError(f"centers has {len(centers)} entries for {len(contacts)} contact sets")
    if exact_margins:
        return [
            is_force_closure(points, normals, None if centers is None else centers[b], cfg)
            for b, (points, normals) in enumerate(contacts)
        ]
    checked = [_check_points_normals(points, normals) for points, normals in contacts]
    refs = [_reference_point(p, None if centers is None else centers[b]) for b, (p, _) in enumerate(checked)]
    sizes = np.array([len(p) for p, _ in checked])
    results: list[ForceClosureResult | None] = [
        ForceClosureResult(False, -math.inf, 0) if k == 0 else None for k in sizes
    ]
    todo = np.flatnonzero(sizes > 0)
    if len(todo):
        p = np.concatenate([checked[b][0] for b in todo])
        n = np.concatenate([checked[b][1] for b in todo])
        owner = np.repeat(np.arange(len(todo)), sizes[todo])
        c = np.stack([refs[b] for b in todo])[owner]
        rho = np.array([_torque_scale(checked[b][0], refs[b], cfg) for b in todo])[owner]
        rows = _wrench_rows(p, n, c, rho, cfg)  # (sum K, R, 6)
        slot = np.arange(len(p)) - np.repeat(np.cumsum(sizes[todo]) - sizes[todo], sizes[todo])
        padded = np.zeros((len(todo), int(sizes.max()), rows.shape[1], _WRENCH_DIM))
        padded[owner, slot] = rows
        mask = np.zeros(padded.shape[:3], dtype=bool)
        mask[owner, slot] = True
        outside, distance = _separating_planes(
            padded.reshape(len(todo), -1, _WRENCH_DIM), mask.reshape(len(todo), -1)
        )
        for i, b in enumerate(todo):
            if outside[i]:
                results[b] = ForceClosureResult(False, -float(distance[i]), int(sizes[b]))
    exact = [b for b, r in enumerate(results) if r is None]
    # Qhull releases the GIL: the sets that need the exact test share the cores.
    workers = min(len(exact) // 4, os.cpu_count() or 1)
    test = lambda b: _wrench_test(checked[b][0], checked[b][1], refs[b], cfg, certify=True)  # noqa: E731
    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            done = list(pool.map(test, exact))
    else:
        done = [test(b) for b in exact]
    for b, r in zip(exact, done, strict=True):
        results[b] = r
    return [r for r in results if r is not None]


_PLANE_ITERATIONS = 64
"""Steps of the separating-plane search; sets it does not settle go to the exact test."""
_PLANE_SLACK = 1e-9
"""Least distance [wrench units] of every wrench from a separating plane for it to count."""


def _separating_planes(
    w: Float[np.ndarray, "B W 6"], mask: Float[np.ndarray, "B W"], iterations: int = _PLANE_ITERATIONS
) -> tuple[np.ndarray, np.ndarray]:
    """Which of B padded wrench sets certainly leave the origin outside their convex hull.

    Gilbert's minimum-norm-point iteration, for all sets at once: ``x`` moves within conv(w)
    towards the origin (``x ← x + t (w_s − x)`` with ``w_s`` the wrench least along ``x`` and
    the exact line-search ``t``). As soon as ``<w_i, x> / ||x|| > slack`` for every wrench i, the
    plane through the origin normal to ``x`` has the whole hull strictly on one side: the origin
    is outside, at least that far. Sets with the origin inside (or on the boundary) are never
    certified; they are what the exact test is for.

    Returns:
        ``outside`` (B,) bool and ``distance`` (B,) the certified lower bound of the origin's
        distance to the hull (0 where not certified).
    """
    B = len(w)
    valid = mask.astype(bool)
    squared = np.where(valid, np.einsum("bwk,bwk->bw", w, w), np.inf)
    x = w[np.arange(B), np.argmin(squared, axis=1)]
    outside = np.zeros(B, dtype=bool)
    distance = np.zeros(B)
    active = np.flatnonzero(valid.any(axis=1))
    for _ in range(iterations):
        if len(active) == 0:
            break
        xa = x[active]
        along = np.where(valid[active], np.einsum("bwk,bk->bw", w[active], xa), np.inf)
        s = np.argmin(along, axis=1)
        least = along[np.arange(len(active)), s]
        norm = np.linalg.norm(xa, axis=1)
        done = least > _PLANE_SLACK * np.maximum(norm, 1e-300)
        outside[active[done]] = True
        distance[active[done]] = least[done] / norm[done]
        v = w[active, s] - xa
        vv = np.einsum("bk,bk->b", v, v)
        t = np.clip(-np.einsum("bk,bk->b", xa, v) / np.maximum(vv, 1e-300), 0.0, 1.0)
        x[active] = xa + t[:, None] * v
        active = active[~done & (vv > 0.0)]
    return outside, distance


def link_barycentres_batch(
    contact_points: Float[ArrayLike, "B K 3"],
    link_labels: Int[ArrayLike, "B K"],
    surface_points: Float[ArrayLike, "P 3"],
    surface_normals: Float[ArrayLike, "P 3"],
    surface_tree: KDTree | None = None,
) -> list[tuple[Float[np.ndarray, "L 3"], Float[np.ndarray, "L 3"], Int[np.ndarray, " L"]]]:
    """:func:`link_barycentres` for B contact sets at once (padding slots labelled < 0).

    Returns B ``(points, normals, links)`` triples, each as :func:`link_barycentres` gives it.
    """
    x = _as_numpy(contact_points, "contact_points")
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"contact_points must have shape (B, K, 3), got {x.shape}")
    labels_in = link_labels.detach().cpu().numpy() if hasattr(link_labels, "detach") else link_labels  # type: ignore[union-attr]
    labels = np.asarray(labels_in)
    if labels.shape != x.shape[:2]:
        raise ValueError(f"link_labels must have shape {x.shape[:2]}, got {labels.shape}")
    if labels.size and not np.issubdtype(labels.dtype, np.integer):
        if not np.all(np.isfinite(labels)) or not np.all(labels == np.round(labels)):
            raise ValueError("link_labels must be integers")
    labels = labels.astype(np.int64)
    B = len(x)
    b, k = np.nonzero(labels >= 0)
    width = int(labels.max(initial=0)) + 1
    groups, inverse = np.unique(b * width + labels[b, k], return_inverse=True)
    counts = np.bincount(inverse, minlength=len(groups)).astype(np.float64)
    barycentres = np.zeros((len(groups), 3))
    for axis in range(3):
        barycentres[:, axis] = np.bincount(inverse, weights=x[b, k, axis], minlength=len(groups)) / counts
    if surface_tree is not None:
        nearest = np.asarray(surface_tree.query(barycentres)[1], dtype=np.int64).reshape(-1)
        s = np.asarray(surface_points, dtype=np.float64)
        sn = np.asarray(surface_normals, dtype=np.float64)
    else:
        s, sn = _check_points_normals(surface_points, surface_normals)
        if len(s) == 0:
            raise ValueError("surface_points is empty")
        nearest = np.zeros(len(barycentres), dtype=np.int64)
        for lo in range(0, len(barycentres), 64):
            chunk = barycentres[lo : lo + 64]
            nearest[lo : lo + 64] = np.argmin(((chunk[:, None] - s[None]) ** 2).sum(-1), axis=1)
    points = s[nearest]
    normals = _unit_normals(sn[nearest]) if len(nearest) else np.zeros((0, 3))
    owner, links = groups // width, groups % width
    bounds = np.searchsorted(owner, np.arange(B + 1))
    return [
        (points[lo:hi].copy(), normals[lo:hi].copy(), links[lo:hi].copy())
        for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)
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
    labels = link_labels.detach().cpu().numpy() if hasattr(link_labels, "detach") else np.asarray(link_labels)  # type: ignore[union-attr]
    if labels.shape != (len(x),):
        raise ValueError(f"link_labels must have shape ({len(x)},), got {labels.shape}")
    return link_barycentres_batch(x[None], labels[None], surface_points, surface_normals, surface_tree)[0]
