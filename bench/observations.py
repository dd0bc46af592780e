"""What a policy can observe, by name. A method lists the names it needs (``Method.observations``)
and the evaluator captures only those, when the policy is asked for an action (rendering is the
CPU bottleneck; DESIGN.md §3).

- ``state``: the env's ``state_dict`` observation (privileged; the expert's).
- ``proprio``: joint positions, the EE (TCP) pose in the robot base, the gripper width.
- ``wrist_cloud``: the wrist camera's segmented point cloud in its OpenCV frame: points, colours,
  a label per point (index into ``labels`` = the task's object keys, then ``gripper``; points of
  neither are dropped), which key is grasped, and the hand–eye transform T^{ee}_c. Segmentation
  is the renderer's ground truth (perception mode ``oracle-seg``); corrupted modes are a method's
  own business (DESIGN.md §7).
- ``wrist_rgb``: the wrist camera's RGB image.
- ``global_rgb`` / ``global_cloud``: the fixed global camera's RGB image / its point cloud in the
  world frame, cropped to the workspace above the table.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tasks.geometry import inv
from tasks.perception import GLOBAL, WRIST, capture, extrinsic_cv, hand_eye

GLOBAL_CROP = ((-0.60, 0.60), (-0.60, 0.60), (0.005, 0.80))  # world x, y, z (m): above the table top


def observe_state(env, raw) -> dict:
    return raw


def observe_proprio(env, raw) -> dict:
    u = env.unwrapped
    qpos = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float32)
    return {"qpos": qpos, "ee_pose": (inv(u.base_pose()) @ u.tcp_pose()).astype(np.float32),
            "gripper_width": float(qpos[-2:].sum())}


def observe_wrist_cloud(env, raw) -> dict:
    u = env.unwrapped
    cap = capture(env, WRIST, rgb=True)
    labels = [*u.object_keys, "gripper"]
    label = np.full(len(cap["seg"]), -1, dtype=np.int16)
    for i, key in enumerate(labels):
        ids = u.gripper_segmentation_ids() if key == "gripper" else u.segmentation_ids(key)
        label[np.isin(cap["seg"], ids)] = i
    keep = label >= 0
    grasped = next((k for k in u.object_keys if u.is_grasped(k)), None)
    return {"points": cap["points"][keep], "rgb": cap["rgb"][keep], "label": label[keep], "labels": labels,
            "grasped": grasped, "T_ee_c": hand_eye(env).astype(np.float32)}


def observe_wrist_rgb(env, raw) -> np.ndarray:
    return capture(env, WRIST, rgb=True)["image"]


def global_view(env) -> dict:
    """One global-camera capture: ``image``, and its cloud in the world frame cropped to the
    workspace above the table (``points``, ``rgb``)."""
    cap = capture(env, GLOBAL, rgb=True)
    T_w_c = inv(extrinsic_cv(env, GLOBAL))
    pts = cap["points"] @ T_w_c[:3, :3].T + T_w_c[:3, 3]
    keep = np.ones(len(pts), dtype=bool)
    for axis, (lo, hi) in enumerate(GLOBAL_CROP):
        keep &= (pts[:, axis] >= lo) & (pts[:, axis] <= hi)
    return {"image": cap["image"], "points": pts[keep].astype(np.float32), "rgb": cap["rgb"][keep]}


def observe_global_rgb(env, raw) -> np.ndarray:
    return capture(env, GLOBAL, rgb=True)["image"]


def observe_global_cloud(env, raw) -> dict:
    g = global_view(env)
    return {"points": g["points"], "rgb": g["rgb"]}


OBSERVATIONS: dict[str, Callable] = {
    "state": observe_state,
    "proprio": observe_proprio,
    "wrist_cloud": observe_wrist_cloud,
    "wrist_rgb": observe_wrist_rgb,
    "global_rgb": observe_global_rgb,
    "global_cloud": observe_global_cloud,
}


def check_observations(names) -> None:
    unknown = [n for n in names if n not in OBSERVATIONS]
    if unknown:
        raise KeyError(f"unknown observation(s) {', '.join(map(repr, unknown))}; available: {', '.join(OBSERVATIONS)}")


def make_observer(names) -> Callable:
    """``observe(env, raw) -> {name: value}`` for the named observations only."""
    names = tuple(names)
    check_observations(names)

    def observe(env, raw) -> dict:
        return {n: OBSERVATIONS[n](env, raw) for n in names}

    return observe
