"""SID's egocentric data augmentation by point-cloud reprojection (paper §III-C, Appendix B; docs/design.md §7).

A demo frame is perturbed by moving the end effector by T^{ee}_{ee_aug} (EE frame). The wrist camera
moves with it (fixed hand–eye T^{ee}_c), so everything rigidly attached to the hand — gripper points
and a grasped object's points — stays where it is in the camera frame, and only the free object's
points move, by T^{c_aug}_c. The relative actions are re-expressed between the perturbed EE poses.

Clouds are (N, 3) float arrays in the camera's OpenCV frame (x right, y down, z forward), metres.
Reprojection is geometric only: surfaces a real perturbed camera would newly see are missing, and
points it would see occluded are kept (the paper does the same).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np

from tasks.geometry import inv, rotation_angle, so3_exp, transform_points


def camera_transform_for_ee_perturbation(T_ee_c: np.ndarray, T_ee_eeaug: np.ndarray) -> np.ndarray:
    """T^{c_aug}_c = ((T^{ee}_c)^{-1} T^{ee}_{ee_aug} T^{ee}_c)^{-1}: maps points from the original
    camera frame into the perturbed camera's frame (§III-C, eq. for T^c_{c_aug})."""
    T_ee_c = np.asarray(T_ee_c, dtype=np.float64)
    T_c_caug = inv(T_ee_c) @ np.asarray(T_ee_eeaug, dtype=np.float64) @ T_ee_c
    return inv(T_c_caug)


def frustum_mask(points: np.ndarray, K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """Points (N, 3) inside the pinhole frustum: near ≤ z ≤ far and the projection (u, v) = K·p/z
    within [0, width) × [0, height).

    Pixel coordinates follow SAPIEN's ``get_intrinsic_matrix`` (pixel i spans [i, i+1), c_x = W/2);
    with an OpenCV-centred K (c_x = (W−1)/2) the border is off by half a pixel.
    """
    points = np.asarray(points, dtype=np.float64)
    z = points[:, 2]
    in_depth = (z >= near) & (z <= far)
    zs = np.where(in_depth, z, 1.0)  # avoid dividing by z ≤ 0; those points are out anyway
    uvw = points @ np.asarray(K, dtype=np.float64).T
    u, v = uvw[:, 0] / zs, uvw[:, 1] / zs
    return in_depth & (u >= 0) & (u < width) & (v >= 0) & (v < height)


def reproject(
    points: np.ndarray,
    labels: np.ndarray,
    movable: np.ndarray | Iterable[int],
    T_caug_c: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    near: float,
    far: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The augmented segmented cloud P^{seg, c_aug} = T^{c_aug}_c·P^{obj} ∪ P^{grip} (§III-C).

    ``movable``: a boolean mask (N,) of the points to move, or the label ids that move (the free target
    object's; never the gripper's or a grasped object's, which move with the camera). Moved points
    that leave the camera frustum (see :func:`frustum_mask`) are culled; the others are never culled.
    Returns (points (M, 3), labels (M,), keep (N,) bool): ``keep`` selects the surviving input points,
    e.g. to carry colours along; the output keeps the input order and dtype.
    """
    points = np.asarray(points)
    labels = np.asarray(labels)
    if points.ndim != 2 or points.shape[1] != 3 or labels.shape != (len(points),):
        raise ValueError(f"expected points (N, 3) and labels (N,); got {points.shape} and {labels.shape}")
    if isinstance(movable, np.ndarray) and movable.dtype == bool:
        if movable.shape != labels.shape:
            raise ValueError(f"movable mask has shape {movable.shape}, expected {labels.shape}")
        move = movable
    else:
        move = np.isin(labels, np.asarray(list(movable)))
    out = points.astype(np.float64, copy=True)
    out[move] = transform_points(np.asarray(T_caug_c, dtype=np.float64), out[move])
    keep = ~move | frustum_mask(out, K, width, height, near, far)
    return out[keep].astype(points.dtype, copy=False), labels[keep], keep


def augment_actions(actions_rel: np.ndarray, T_aug: np.ndarray) -> np.ndarray:
    """Actions between perturbed EE poses: a_aug_t = T_aug(t)^{-1} · a_t · T_aug(t+1) (§III-C).

    ``actions_rel`` (T, 4, 4): a_t = T^{ee_t}_{ee_{t+1}}. ``T_aug`` (T+1, 4, 4) or (T, 4, 4): per-frame
    perturbations T^{ee_t}_{ee_aug,t}. With T+1 of them the last action ends at the given
    perturbation. With T, the frame after the last action keeps the last frame's perturbation,
    T_aug(T) := T_aug(T−1), so the last action is a_{T−1} conjugated by it; for a decaying schedule that
    perturbation is the identity and the last action is unchanged. Then T^w_{ee_aug}(t) · a_aug_t =
    T^w_{ee_aug}(t+1) with T^w_{ee_aug}(t) = T^w_{ee}(t) · T_aug(t).
    """
    a = np.asarray(actions_rel, dtype=np.float64)
    P = np.asarray(T_aug, dtype=np.float64)
    n = len(a)
    if len(P) == n:
        P = np.concatenate([P, P[-1:]], axis=0)
    if a.shape[1:] != (4, 4) or P.shape != (n + 1, 4, 4):
        raise ValueError(f"expected actions (T, 4, 4) and T_aug (T or T+1, 4, 4); got {a.shape} and {np.shape(T_aug)}")
    return inv(P[:-1]) @ a @ P[1:]


def ee_perturbation(xi: np.ndarray) -> np.ndarray:
    """[Δp, ω] (…, 6) → the EE-frame perturbation T^{ee}_{ee_aug} = (Δp, Exp(ω)) (…, 4, 4)."""
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = so3_exp(xi.reshape(-1, 6)[:, 3:]).reshape(xi.shape[:-1] + (3, 3))
    T[..., :3, 3] = xi[..., :3]
    T[..., 3, 3] = 1.0
    return T


def sample_perturbations(n: int, max_trans: float, max_rot: float, m_low: float, m_high: float, rng: np.random.Generator) -> np.ndarray:
    """n perturbation vectors [Δp, ω] (n, 6): range magnitude m ~ U[m_low, m_high] (:func:`perturbation_magnitude`),
    direction uniform on the unit 6-sphere of range-normalised coordinates [Δp/max_trans, ω/max_rot]."""
    u = rng.normal(size=(n, 6))
    size = np.maximum(np.linalg.norm(u[:, :3], axis=1), np.linalg.norm(u[:, 3:], axis=1))
    m = rng.uniform(m_low, m_high, size=n)
    return u * (m / size)[:, None] * np.array([max_trans] * 3 + [max_rot] * 3)


def perturbation_magnitude(T_ee_eeaug: np.ndarray, max_trans: float, max_rot: float) -> float:
    """m = max(‖Δp‖/max_trans, θ/max_rot) of an EE perturbation: the ID range is m ≤ 1 (Appendix B)."""
    T = np.asarray(T_ee_eeaug, dtype=np.float64)
    return max(float(np.linalg.norm(T[:3, 3])) / max_trans, rotation_angle(T[:3, :3]) / max_rot)


def decaying_perturbations(
    n_steps: int,
    max_trans: float,
    max_rot: float,
    rng: np.random.Generator,
    schedule: Literal["cosine", "linear"] = "cosine",
) -> np.ndarray:
    """Per-frame ID perturbations T^{ee_t}_{ee_aug,t} (n_steps, 4, 4) along an approach segment (Appendix B).

    One perturbation ξ = [Δp, ω] is drawn in the ID range (‖Δp‖ ≤ max_trans m, ‖ω‖ ≤ max_rot rad, see
    :func:`perturbation_magnitude`) and scaled by a factor s(t) that decays from 1 at the segment's
    first frame to 0 at its last: T_aug(t) = (s(t)·Δp, Exp(s(t)·ω)), identity at the end, so the
    augmented trajectory contracts smoothly onto the demo. ``cosine``: s = (1 + cos(π t/(n−1)))/2
    (zero slope at both ends); ``linear``: s = 1 − t/(n−1). A one-frame segment is its own end: identity.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be ≥ 1, got {n_steps}")
    if schedule not in ("cosine", "linear"):
        raise ValueError(f"unknown schedule {schedule!r}; expected 'cosine' or 'linear'")
    xi = sample_perturbations(1, max_trans, max_rot, 0.0, 1.0, rng)[0]
    t = np.linspace(0.0, 1.0, n_steps) if n_steps > 1 else np.ones(1)
    s = 0.5 * (1.0 + np.cos(np.pi * t)) if schedule == "cosine" else 1.0 - t
    return ee_perturbation(s[:, None] * xi)


def outer_perturbations(
    n_steps: int,
    max_trans: float,
    max_rot: float,
    rng: np.random.Generator,
    outer: tuple[float, float] = (1.5, 3.0),
) -> np.ndarray:
    """Per-frame OOD perturbations (n_steps, 4, 4) from an outer range disjoint from the ID range (§III-C, Appendix B).

    Each frame along the trajectory gets its own bounded perturbation ("each point along the original
    trajectory"), of range magnitude m ∈ [outer[0], outer[1]] with outer[0] > 1, so every sample lies
    outside the ID range m ≤ 1 by a margin. These are negatives for the ID-confidence head only, never
    action targets, so independent frames are fine. outer[1]·max_rot must stay ≤ π: a larger angle
    would wrap to a smaller rotation and could fall back inside the ID range.
    """
    lo, hi = outer
    if not 1.0 < lo <= hi:
        raise ValueError(f"outer range must satisfy 1 < low ≤ high, got {outer}")
    if hi * max_rot > np.pi:
        raise ValueError(f"outer[1]·max_rot = {hi * max_rot:.3f} rad exceeds π")
    return ee_perturbation(sample_perturbations(n_steps, max_trans, max_rot, lo, hi, rng))
