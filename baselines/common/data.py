"""The demos and the action/state representation of the trained baselines.

Actions: both networks predict the recorded controller action (absolute ``pd_ee_pose`` EE target
and gripper command) with its rotation as a 6-D rotation (10-d); :func:`to_controller` maps the
output back to the controller's 7-d xyz + Euler XYZ + gripper (the configuration modules say why).
"""

from __future__ import annotations

import h5py
import numpy as np
import torch
from mani_skill.utils.geometry.rotation_conversions import euler_angles_to_matrix, matrix_to_euler_angles

from bench.dataset import DemoWindows, trajectory_names
from tasks.geometry import rot6d, rot6d_to_matrix


# ---------------------------------------------------------------------------------------------- actions and state
def from_controller(actions: np.ndarray) -> np.ndarray:
    """(..., 7) controller actions (xyz, Euler XYZ, gripper) → (..., 10) xyz, rot6d, gripper."""
    a = np.asarray(actions, dtype=np.float64)
    R = euler_angles_to_matrix(torch.as_tensor(a[..., 3:6]), "XYZ").numpy()
    return np.concatenate([a[..., :3], rot6d(R), a[..., 6:7]], axis=-1).astype(np.float32)


def to_controller(actions: np.ndarray) -> np.ndarray:
    """(..., 10) xyz, rot6d, gripper → (..., 7) controller actions (the rotation re-orthonormalised)."""
    a = np.asarray(actions, dtype=np.float64)
    euler = matrix_to_euler_angles(torch.as_tensor(rot6d_to_matrix(a[..., 3:9])), "XYZ").numpy()
    return np.concatenate([a[..., :3], euler, a[..., 9:10]], axis=-1).astype(np.float32)


def ee_state(ee_pose: np.ndarray, gripper_width: np.ndarray) -> np.ndarray:
    """(..., 10) DP3's state: TCP xyz and rot6d in the robot base, gripper width."""
    T = np.asarray(ee_pose, dtype=np.float64)
    g = np.asarray(gripper_width, dtype=np.float64)[..., None]
    return np.concatenate([T[..., :3, 3], rot6d(T[..., :3, :3]), g], axis=-1).astype(np.float32)


# ---------------------------------------------------------------------------------------------- demos
def load_demos(demos, obs_keys: list[str], array_keys: list[str] = ()) -> tuple[DemoWindows, dict[str, np.ndarray]]:
    """The demo set through :class:`DemoWindows` (low-dimensional ``obs_keys`` and the controller
    actions) plus the large per-step arrays ``array_keys`` (images, clouds) read straight from the
    files in the same episode order (DemoWindows' statistics would flatten them into float64)."""
    ds = DemoWindows(demos, obs_keys=obs_keys, action_form="controller", n_obs=1, horizon=1)
    arrays: dict[str, list[np.ndarray]] = {k: [] for k in array_keys}
    for s in ds.sets:
        with h5py.File(s.h5, "r") as f:
            for name in trajectory_names(f):
                for k in array_keys:
                    arrays[k].append(f[name]["sid_bench"][k][:])
    return ds, {k: v for k, v in arrays.items()}


def flatten_episodes(episodes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenated per-step arrays, each episode's start offset and length."""
    lengths = np.array([len(e) for e in episodes])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return np.concatenate(episodes), starts, lengths
