"""Pose conversions: the one place that turns SAPIEN poses (p, q=wxyz) into 4×4 matrices and back.

Learning code uses 4×4 matrices or (p, rot6d); sim code uses ``sapien.Pose``. Rotations go through
scipy (scalar-last internally); the pd_ee_pose action uses ManiSkill's own Euler-XYZ conversion.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.geometry.rotation_conversions import (
    euler_angles_to_matrix,
    matrix_to_euler_angles,
)
from scipy.spatial.transform import Rotation


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]]).as_matrix()


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    q = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()
    q = q[..., [3, 0, 1, 2]]
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)  # canonical sign: w ≥ 0


def pq_to_matrix(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, :3] = quat_wxyz_to_matrix(q_wxyz)
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pose_to_matrix(pose) -> np.ndarray:
    """``sapien.Pose`` or ManiSkill batched ``Pose`` (first env) → 4×4."""
    if isinstance(pose, sapien.Pose):
        return pq_to_matrix(pose.p, pose.q)
    p, q = pose.p, pose.q
    if isinstance(p, torch.Tensor):
        p, q = p.detach().cpu().numpy(), q.detach().cpu().numpy()
    return pq_to_matrix(np.asarray(p).reshape(-1, 3)[0], np.asarray(q).reshape(-1, 4)[0])


def matrix_to_pose(T: np.ndarray) -> sapien.Pose:
    T = np.asarray(T, dtype=np.float64)
    return sapien.Pose(p=T[:3, 3].astype(np.float32), q=matrix_to_quat_wxyz(T[:3, :3]).astype(np.float32))


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (batched over leading axes)."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ t[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def yaw_matrix(yaw: float) -> np.ndarray:
    return Rotation.from_euler("z", yaw).as_matrix()


def yaw_quat(yaw: float) -> np.ndarray:
    return matrix_to_quat_wxyz(yaw_matrix(yaw))


def yaw_of(R: np.ndarray) -> float:
    """Heading of a rotation's x axis in the world xy plane."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def rotation_angle(R: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(R).as_rotvec()))


def so3_log(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_rotvec()


def so3_exp(w: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(w, dtype=np.float64)).as_matrix()


def rot6d(R: np.ndarray) -> np.ndarray:
    """First two columns of R, flattened (Zhou et al. 2019)."""
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rot6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    b2 = a2 / np.linalg.norm(a2, axis=-1, keepdims=True)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def ee_pose_action(T_base_ee: np.ndarray, gripper: float) -> np.ndarray:
    """The ``pd_ee_pose`` action (root frame: xyz, Euler-XYZ as ManiSkill defines it, gripper)."""
    euler = matrix_to_euler_angles(torch.as_tensor(T_base_ee[:3, :3], dtype=torch.float64), "XYZ")
    return np.concatenate([T_base_ee[:3, 3], euler.numpy(), [gripper]]).astype(np.float32)


def action_to_ee_pose(action: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ee_pose_action` for the pose part."""
    T = np.eye(4)
    T[:3, :3] = euler_angles_to_matrix(torch.as_tensor(action[3:6], dtype=torch.float64), "XYZ").numpy()
    T[:3, 3] = action[:3]
    return T


def look_down(yaw: float = 0.0) -> np.ndarray:
    """Rotation of a TCP whose approach axis (z) points down, with its x axis at heading ``yaw``."""
    return yaw_matrix(yaw) @ np.diag([1.0, -1.0, -1.0])


def nearest_heading(yaw: float, period: float, ref: float) -> float:
    """Among ``yaw + k·period``, the heading closest to ``ref`` (fewest wrist turns)."""
    return float(yaw + np.round((ref - yaw) / period) * period)
