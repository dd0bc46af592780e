"""SE(3) geometry of SID's motion field: normalised distance, twist to a demo state, sliding step.

Conventions (docs/design.md §4, §7):

- A pose is a 4×4 float64 matrix; ``x = T^c_obj`` is the object's pose in the wrist camera's OpenCV
  frame, ``p = x[:3, 3]`` (metres) and ``R = x[:3, :3]``.
- Rotations are handled as matrices, so there is no quaternion double cover to resolve: the geodesic
  angle ``θ = ‖Log(R_aᵀ R_b)‖ ∈ [0, π]`` equals the paper's quaternion angle ``2·acos|⟨q_a, q_b⟩|``
  with the sign already handled.
- The twist is the paper's decoupled one (§III-B): ``Δ = [p* − p, ω]`` with ``ω = Log(R* Rᵀ)``, a
  rotation vector in the camera frame applied on the left; the position is moved in a straight line,
  not along the SE(3) screw.
- Symmetry ``"z"``: continuous symmetry about the object's own z axis (tape ring, cup). The object
  poses ``R`` and ``R·Rot_z(φ)`` are then the same state, and distances and twists are taken to the
  closest symmetric equivalent. Only the z axis's direction matters; a discrete flip symmetry (a ring
  that is also symmetric upside down) is not modelled.

Functions broadcast over leading axes unless they say otherwise.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from tasks.geometry import so3_exp, so3_log

Symmetry = Literal["none", "z"]
SYMMETRIES: tuple[str, ...] = ("none", "z")

_EPS = 1e-12
_NEAREST_CHUNK = 1 << 20  # pose pairs per block in nearest_batch (≈ 100 MB of temporaries)


def _check_symmetry(symmetry: str) -> None:
    if symmetry not in SYMMETRIES:
        raise ValueError(f"unknown symmetry {symmetry!r}; expected one of {SYMMETRIES}")


def _log_batched(R: np.ndarray) -> np.ndarray:
    """so3_log over arbitrary leading axes (scipy takes one batch axis at most)."""
    R = np.asarray(R, dtype=np.float64)
    return so3_log(R.reshape(-1, 3, 3)).reshape(R.shape[:-2] + (3,))


def _exp_batched(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w, dtype=np.float64)
    return so3_exp(w.reshape(-1, 3)).reshape(w.shape[:-1] + (3, 3))


def _axis_alignment_rotvec(a: np.ndarray, b: np.ndarray, fallback_axis: np.ndarray) -> np.ndarray:
    """Rotation vector of the smallest rotation taking unit vector ``a`` to unit vector ``b``.

    ``fallback_axis`` (⊥ ``a``) is used when ``a`` and ``b`` are antiparallel, where every axis ⊥ ``a``
    gives a rotation by π and the minimiser is not unique.
    """
    cross = np.cross(a, b)
    s = np.linalg.norm(cross, axis=-1)
    c = np.sum(a * b, axis=-1)
    angle = np.arctan2(s, c)  # accurate at 0 and π, unlike arccos(c)
    axis = np.where((s > _EPS)[..., None], cross / np.maximum(s, _EPS)[..., None], fallback_axis)
    # parallel (s ≈ 0, c > 0): angle ≈ 0 and the rotation vector is ≈ cross itself
    return np.where(((s <= _EPS) & (c > 0))[..., None], cross, axis * angle[..., None])


def rotation_distance(R_a: np.ndarray, R_b: np.ndarray, symmetry: Symmetry = "none") -> np.ndarray:
    """Geodesic angle θ(R_a, R_b) in radians, in [0, π] (§III-B, eq. se3_metric).

    With ``symmetry="z"`` it is ``min_φ θ(R_a, R_b·Rot_z(φ))``: the set ``{R_aᵀ R_b Rot_z(φ)}`` is
    every rotation taking e_z to ``R_aᵀ R_b e_z``, and the smallest of them turns by the angle between
    the two objects' z axes.
    """
    _check_symmetry(symmetry)
    R_a, R_b = np.asarray(R_a, dtype=np.float64), np.asarray(R_b, dtype=np.float64)
    if symmetry == "z":
        z_a, z_b = R_a[..., :, 2], R_b[..., :, 2]
        return np.arctan2(np.linalg.norm(np.cross(z_a, z_b), axis=-1), np.sum(z_a * z_b, axis=-1))
    # closed form on M = R_aᵀ R_b, batched for the nearest-neighbour search (scipy's Log re-orthogonalises
    # every matrix and is ≈ 10× slower there): sin θ = ‖vee(M − Mᵀ)‖/2, cos θ = (tr M − 1)/2, and atan2
    # keeps full precision near 0 and π, where arccos of the trace alone does not
    M = np.swapaxes(R_a, -1, -2) @ R_b
    vee = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], axis=-1)
    return np.arctan2(0.5 * np.linalg.norm(vee, axis=-1), 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1.0))


def normalized_distance(x: np.ndarray, y: np.ndarray, sigma_p: float, sigma_r: float, symmetry: Symmetry = "none") -> float | np.ndarray:
    """Normalised SE(3) distance d = sqrt(‖p_x − p_y‖²/σ_p² + θ(R_x, R_y)²/σ_r²) (§III-B, eq. se3_metric).

    ``sigma_p`` in metres, ``sigma_r`` in radians; d is dimensionless. A float for two single poses,
    else an array over the broadcast leading axes.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    dp = np.linalg.norm(x[..., :3, 3] - y[..., :3, 3], axis=-1) / sigma_p
    dr = rotation_distance(x[..., :3, :3], y[..., :3, :3], symmetry) / sigma_r
    d = np.sqrt(dp**2 + dr**2)
    return float(d) if d.ndim == 0 else d


def closest_symmetric_rotation(R: np.ndarray, R_star: np.ndarray, symmetry: Symmetry = "none") -> np.ndarray:
    """The equivalent of ``R_star`` under the object's symmetry that is closest to ``R``.

    For ``"z"`` it is ``Exp(ω) R`` with ω the smallest rotation taking R's z axis onto R*'s, which
    maps e_z to R*'s z axis and hence equals ``R*·Rot_z(φ)`` for some φ.
    """
    _check_symmetry(symmetry)
    R, R_star = np.asarray(R, dtype=np.float64), np.asarray(R_star, dtype=np.float64)
    if symmetry == "none":
        return np.broadcast_to(R_star, np.broadcast_shapes(R.shape, R_star.shape)).copy()
    w = _axis_alignment_rotvec(R[..., :, 2], R_star[..., :, 2], R[..., :, 0])
    return _exp_batched(w) @ R


def twist(x: np.ndarray, x_star: np.ndarray, symmetry: Symmetry = "none") -> np.ndarray:
    """The 6D displacement Δ(x → x*) = [p* − p, ω], ω = Log(R* Rᵀ) in the camera frame (§III-B).

    Units: metres and radians. For a symmetric object R* is first replaced by its closest symmetric
    equivalent, so ‖ω‖ = rotation_distance(R, R*, symmetry).
    """
    _check_symmetry(symmetry)
    x, x_star = np.asarray(x, dtype=np.float64), np.asarray(x_star, dtype=np.float64)
    R, R_star = x[..., :3, :3], x_star[..., :3, :3]
    if symmetry == "z":
        w = _axis_alignment_rotvec(R[..., :, 2], R_star[..., :, 2], R[..., :, 0])
    else:
        w = _log_batched(R_star @ np.swapaxes(R, -1, -2))
    dp = x_star[..., :3, 3] - x[..., :3, 3]
    dp, w = np.broadcast_arrays(dp, w)
    return np.concatenate([dp, w], axis=-1)


def apply_twist(x: np.ndarray, delta: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """The sliding step x' = (p + α Δp, Exp(α ω) R) (§III-B "Learning and execution"; docs/design.md §7).

    With α = 1 and Δ = twist(x, x*), x' is x* (up to the object's symmetry).
    """
    x, delta = np.asarray(x, dtype=np.float64), np.asarray(delta, dtype=np.float64)
    shape = np.broadcast_shapes(x.shape[:-2], delta.shape[:-1])
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = _exp_batched(alpha * delta[..., 3:]) @ x[..., :3, :3]
    out[..., :3, 3] = x[..., :3, 3] + alpha * delta[..., :3]
    out[..., 3, 3] = 1.0
    return out


def nearest_batch(
    X: np.ndarray, X_demo: np.ndarray, sigma_p: float, sigma_r: float, symmetry: Symmetry = "none"
) -> tuple[np.ndarray, np.ndarray]:
    """For each pose of ``X`` (B, 4, 4): the index of its nearest demo state in ``X_demo`` (N, 4, 4)
    and the normalised distance to it, x*(x) = argmin_j d(x, x_j) (§III-B). Returns ((B,) int, (B,))."""
    X, X_demo = np.asarray(X, dtype=np.float64), np.asarray(X_demo, dtype=np.float64)
    if X.ndim != 3 or X_demo.ndim != 3 or len(X_demo) == 0:
        raise ValueError(f"expected X (B, 4, 4) and a non-empty X_demo (N, 4, 4); got {X.shape} and {X_demo.shape}")
    idx = np.empty(len(X), dtype=np.int64)
    dist = np.empty(len(X))
    step = max(1, _NEAREST_CHUNK // len(X_demo))  # bound the (chunk, N) pair matrices
    for s in range(0, len(X), step):
        d = normalized_distance(X[s : s + step, None], X_demo[None], sigma_p, sigma_r, symmetry)
        j = np.argmin(d, axis=1)
        idx[s : s + step] = j
        dist[s : s + step] = d[np.arange(len(j)), j]
    return idx, dist


def nearest(x: np.ndarray, X_demo: np.ndarray, sigma_p: float, sigma_r: float, symmetry: Symmetry = "none") -> tuple[int, float]:
    """Index of the demo state nearest to one pose ``x`` (4, 4) and the normalised distance to it (§III-B)."""
    idx, dist = nearest_batch(np.asarray(x, dtype=np.float64)[None], X_demo, sigma_p, sigma_r, symmetry)
    return int(idx[0]), float(dist[0])
