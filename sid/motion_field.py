"""SID's object-centric motion field without learning: the regression target v*(x), its execution
as a camera / end-effector motion, and the sampling of the bounded pose domain Ω (paper §III-B).

x = T^c_obj (object pose in the wrist camera's OpenCV frame, 4×4, metres); X_demo (N, 4, 4) are the
approach-segment states of the demos. A field value v is a 6-vector [v_p (m), v_ω (rad)] in the camera
frame, executed as the sliding step ``se3.apply_twist(x, v, α)``. The MLP f_θ that regresses v* is
separate work; this module is its ground truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from sid.se3 import Symmetry, nearest_batch, twist
from tasks.geometry import inv, so3_exp


def field_targets(
    X: np.ndarray,
    X_demo: np.ndarray,
    sigma_p: float,
    sigma_r: float,
    eta_gain: float,
    eta_max: float,
    symmetry: Symmetry = "none",
) -> np.ndarray:
    """v*(x) = η(d) · Δ̂(x → x*) for a batch of poses X (B, 4, 4) → (B, 6) (§III-B, eq. target_direction).

    The unit direction is taken on the σ-normalised twist u = [Δp/σ_p, ω/σ_r], whose norm is the
    normalised distance d(x, x*) itself; the step η(d)·û is then mapped back to physical units
    [σ_p·(·), σ_r·(·)], so v* is in metres and radians. η(d) = min(eta_gain·d, eta_max) is the
    paper's "η(d) ∝ d with clipping" and is dimensionless (a length in σ units): with eta_gain = 1 and
    no cap v* = Δ, the full twist to x*; eta_max caps one step at eta_max σ-units. v* = 0 on a demo
    state. Executing v* with step α·eta_gain ≤ 1 shrinks d(x, x*) by the factor 1 − α·η(d)/d.
    """
    X = np.asarray(X, dtype=np.float64)
    idx, _ = nearest_batch(X, X_demo, sigma_p, sigma_r, symmetry)
    delta = twist(X, np.asarray(X_demo, dtype=np.float64)[idx], symmetry)
    scale = np.array([sigma_p] * 3 + [sigma_r] * 3)
    u = delta / scale
    d = np.linalg.norm(u, axis=-1)  # = d(x, x*): ‖ω‖ is the (symmetry-reduced) geodesic angle
    eta = np.minimum(eta_gain * d, eta_max)
    # on a demo state the direction is undefined and the step is zero
    u_hat = np.where((d > 1e-12)[:, None], u / np.maximum(d, 1e-12)[:, None], 0.0)
    return eta[:, None] * u_hat * scale


def field_target(
    x: np.ndarray,
    X_demo: np.ndarray,
    sigma_p: float,
    sigma_r: float,
    eta_gain: float,
    eta_max: float,
    symmetry: Symmetry = "none",
) -> np.ndarray:
    """v*(x) for one pose x (4, 4) → (6,) [m, rad]; see :func:`field_targets` (§III-B)."""
    return field_targets(np.asarray(x, dtype=np.float64)[None], X_demo, sigma_p, sigma_r, eta_gain, eta_max, symmetry)[0]


def camera_motion_for(x: np.ndarray, x_next: np.ndarray) -> np.ndarray:
    """T^c_{c'} = x · x'^{-1}: the camera motion that makes a static object appear at x' (docs/design.md §7).

    The object is fixed in the world, T^w_c x = T^w_{c'} x' with T^w_{c'} = T^w_c T^c_{c'}.
    """
    return np.asarray(x, dtype=np.float64) @ inv(x_next)


def ee_motion_for(T_c_cprime: np.ndarray, T_ee_c: np.ndarray) -> np.ndarray:
    """T^{ee}_{ee'} = T^{ee}_c T^c_{c'} (T^{ee}_c)^{-1}: the EE motion that moves the rigidly mounted
    camera by T^c_{c'} (hand–eye T^{ee}_c; docs/design.md §7). Execute it as the target T^{base}_{ee} T^{ee}_{ee'}."""
    T_ee_c = np.asarray(T_ee_c, dtype=np.float64)
    return T_ee_c @ np.asarray(T_c_cprime, dtype=np.float64) @ inv(T_ee_c)


def sample_domain(
    n: int,
    rng: np.random.Generator,
    pos_low: Sequence[float] | np.ndarray,
    pos_high: Sequence[float] | np.ndarray,
    rot_axes: Sequence[Sequence[float]] | np.ndarray = (),
    rot_low: Sequence[float] | np.ndarray = (),
    rot_high: Sequence[float] | np.ndarray = (),
    R_center: np.ndarray | None = None,
    axes_frame: Literal["camera", "object"] = "camera",
) -> np.ndarray:
    """n object poses (n, 4, 4) drawn uniformly from a bounded domain Ω for regressing the field (§III-B).

    Position: uniform in the box [pos_low, pos_high] (camera frame, metres). Rotation: an angle
    θ_k ~ U[rot_low_k, rot_high_k] (radians) about each unit axis a_k, composed as
    R = Exp(θ_1 a_1) ⋯ Exp(θ_K a_K) · R_center for ``axes_frame="camera"`` (axes fixed in the camera
    frame, the frame the field's twist lives in) or R = R_center · Exp(θ_1 a_1) ⋯ Exp(θ_K a_K) for
    ``"object"`` (axes of the object's own frame, e.g. its up axis for a yaw range). Uniform per
    coordinate, not Haar-uniform on SO(3). Randomness only from ``rng``.
    """
    pos_low, pos_high = np.asarray(pos_low, dtype=np.float64), np.asarray(pos_high, dtype=np.float64)
    axes = np.asarray(rot_axes, dtype=np.float64).reshape(-1, 3)
    lo, hi = np.asarray(rot_low, dtype=np.float64).reshape(-1), np.asarray(rot_high, dtype=np.float64).reshape(-1)
    if pos_low.shape != (3,) or pos_high.shape != (3,) or np.any(pos_high < pos_low):
        raise ValueError("pos_low/pos_high must be 3-vectors with pos_low ≤ pos_high")
    if not (len(axes) == len(lo) == len(hi)) or np.any(hi < lo):
        raise ValueError("rot_axes, rot_low and rot_high must have one entry per axis with rot_low ≤ rot_high")
    if axes_frame not in ("camera", "object"):
        raise ValueError(f"axes_frame must be 'camera' or 'object', got {axes_frame!r}")
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    R = np.broadcast_to(np.eye(3) if R_center is None else np.asarray(R_center, dtype=np.float64)[:3, :3], (n, 3, 3)).copy()
    out = np.zeros((n, 4, 4))
    out[:, :3, 3] = rng.uniform(pos_low, pos_high, size=(n, 3))
    out[:, 3, 3] = 1.0
    A = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()  # E_1 ⋯ E_K, the same product in both frames
    for a, low, high in zip(axes, lo, hi, strict=True):
        A = A @ so3_exp(rng.uniform(low, high, size=(n, 1)) * a).reshape(n, 3, 3)
    R = A @ R if axes_frame == "camera" else R @ A
    out[:, :3, :3] = R
    return out
