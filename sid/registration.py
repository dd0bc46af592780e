"""Point-to-point ICP (Besl & McKay 1992) for the ``icp`` pose estimator (issue 5, docs/design.md §7).

The estimator registers the *observed* segment (camera frame, a partial view) to the object's model
points (object frame), so a point on the hidden side of the model never counts against a fit.
``A`` below is always the camera → object transform, the inverse of the pose T^c_obj it estimates.
Open3D's ``registration_icp`` (point-to-point) does the same steps; it is not used because its
wheel is 450 MB with a GUI stack, for a k-d tree and a 3×3 SVD that scipy and numpy already have.
Point-to-point slides slowly along the large flat faces these objects show (≈ 1 mm per iteration
on the test object), hence the long schedules; a linearised point-to-plane step was tried and stuck
2–5 cm off on the test object of tests/test_sid_icp.py from most starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation


def rigid_fit(P: np.ndarray, Q: np.ndarray, upright: bool = False) -> np.ndarray:
    """The 4×4 rigid transform that maps points P (N, 3) onto Q (N, 3) in least squares (Kabsch).
    ``upright``: rotations about z only (the 2-D Kabsch; z is then a translation only)."""
    cp, cq = P.mean(0), Q.mean(0)
    H = (P - cp).T @ (Q - cq)
    if upright:
        th = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
        R = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0], [0.0, 0.0, 1.0]])
    else:
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])  # a rotation, never a reflection
        R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cq - R @ cp
    return T


@dataclass(frozen=True)
class Fit:
    A: np.ndarray  # camera → object (4×4)
    fitness: float  # fraction of the observed points within ``max_dist`` of the model (Open3D's fitness)
    rmse: float  # of those inliers (m)


def icp(tree: cKDTree, model: np.ndarray, seg: np.ndarray, A: np.ndarray, schedule: tuple[tuple[int, float], ...],
        upright: bool = False) -> Fit:
    """Refine A (camera → object) so ``seg`` (N, 3, camera frame) lies on ``model`` (the points of
    ``tree``). ``schedule``: (iterations, max correspondence distance in m) phases, coarse to fine; the
    fit is scored at the last phase's distance. ``upright``: the updates turn about the object's z
    only (A already has it along the world's up), a 4-DoF registration."""
    A = np.array(A, dtype=np.float64)
    for iters, max_dist in schedule:
        for _ in range(iters):
            P = seg @ A[:3, :3].T + A[:3, 3]
            d, idx = tree.query(P, distance_upper_bound=max_dist)
            ok = np.isfinite(d)
            if ok.sum() < 3:
                break
            dA = rigid_fit(P[ok], model[idx[ok]], upright)
            A = dA @ A
            if np.linalg.norm(dA[:3, 3]) < 1e-5 and np.abs(dA[:3, :3] - np.eye(3)).max() < 1e-5:
                break
    P = seg @ A[:3, :3].T + A[:3, 3]
    d, _ = tree.query(P, distance_upper_bound=schedule[-1][1])
    ok = np.isfinite(d)
    return Fit(A, float(ok.mean()) if len(ok) else 0.0, float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else np.inf)


def rotation_hypotheses(n: int, up: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """(n, 3, 3) object → camera rotations to start a registration from.

    ``up``: the world's up direction in the camera frame (known from the arm's kinematics). Objects
    that stand on the table have their z axis along it, so the hypotheses are n yaws about it.
    Without it: the identity and n − 1 uniform random rotations from a fixed seed."""
    if up is None:
        R = Rotation.random(max(n - 1, 0), random_state=seed).as_matrix().reshape(-1, 3, 3)
        return np.concatenate([np.eye(3)[None], R])
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    a = np.cross([0.0, 0.0, 1.0], up)  # the rotation taking the object's z onto ``up``
    s, c = np.linalg.norm(a), float(up[2])
    align = Rotation.from_rotvec(a / s * np.arctan2(s, c)).as_matrix() if s > 1e-9 else np.diag([1.0, np.sign(c), np.sign(c)])
    yaws = Rotation.from_euler("z", (np.arange(n) * 2 * np.pi / n)[:, None]).as_matrix()
    return align[None] @ yaws


def global_fit(tree: cKDTree, model: np.ndarray, seg: np.ndarray, rotations: np.ndarray,
               coarse: tuple[tuple[int, float], ...], fine: tuple[tuple[int, float], ...], keep: int = 6,
               upright: bool = False, levels: int = 3) -> Fit:
    """Registration from no initial pose. Hypotheses: each of ``rotations`` (object → camera) with
    the segment's centroid put at ``levels`` heights along the model's z (its centroid, and evenly
    between its lowest and highest points: a partial view of a tall object is centred near the part
    in view, not near the model's centroid). All run the ``coarse`` schedule; the ``keep`` best
    (fitness, then rmse) go on with ``fine``."""
    c_seg, c_model = seg.mean(0), model.mean(0)
    lo, hi = model[:, 2].min(), model[:, 2].max()
    heights = [c_model[2]] + list(lo + (hi - lo) * (np.arange(1, levels) - 0.5) / (levels - 1)) if levels > 1 else [c_model[2]]
    fits = []
    for R in rotations:
        for h in heights:
            A = np.eye(4)
            A[:3, :3] = R.T
            A[:3, 3] = np.r_[c_model[:2], h] - R.T @ c_seg
            fits.append(icp(tree, model, seg, A, coarse, upright))
    fits.sort(key=lambda f: (-f.fitness, f.rmse))
    best = [icp(tree, model, seg, f.A, fine, upright) for f in fits[:keep]]
    return min(best, key=lambda f: (-f.fitness, f.rmse))
