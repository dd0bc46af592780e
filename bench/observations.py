"""What a policy can observe, by name. A method lists the names it needs (``Method.observations``)
and the evaluator captures only those, when the policy is asked for an action (rendering is the
CPU bottleneck; docs/design.md §3).

- ``state``: the env's ``state_dict`` observation (privileged; the expert's).
- ``proprio``: joint positions, the EE (TCP) pose in the robot base, the gripper width.
- ``wrist_cloud``: the wrist camera's segmented point cloud in its OpenCV frame: points, colours,
  a label per point (index into ``labels`` = the task's object keys, then ``gripper``; points of
  neither are dropped), which key is grasped, and the hand–eye transform T^{ee}_c. Segmentation
  is the renderer's ground truth (perception mode ``oracle-seg``); corrupted modes are a method's
  own business (docs/design.md §7). In ``clutter`` the distractors' points come separately
  (``distractor_points``, ``distractor_label`` = index into the active distractors,
  ``distractor_lookalike``: which of them have a target's size), for a segmentation-corruption
  model that confuses a target with a look-alike.
- ``object_poses``: ground-truth T^c_obj of every object key and of every active distractor in
  the wrist camera's frame, and the camera's intrinsics. Privileged: the stand-in a pose
  estimator (e.g. SID's ``noisy-oracle``, docs/design.md §7) reads, adding its declared noise model;
  a method using it says so in its ``perception`` mode.
- ``wrist_rgb``: the wrist camera's RGB image; ``wrist_rgb_small``: the same as the demos store
  it (``wrist/image``), block-averaged to ``WRIST_IMAGE_SIZE``².
- ``global_rgb`` / ``global_cloud``: the fixed global camera's RGB image / its point cloud in the
  world frame, cropped to the workspace above the table.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tasks.geometry import inv
from tasks.perception import GLOBAL, WRIST, capture, extrinsic_cv, hand_eye

GLOBAL_CROP = ((-0.60, 0.60), (-0.60, 0.60), (0.005, 0.80))  # world x, y, z (m): above the table top
WRIST_IMAGE_SIZE = 128  # the wrist RGB image as image policies get it (the global camera's size)


def observe_state(env, raw) -> dict:
    return raw


def observe_proprio(env, raw) -> dict:
    u = env.unwrapped
    qpos = u.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float32)
    return {"qpos": qpos, "ee_pose": (inv(u.base_pose()) @ u.tcp_pose()).astype(np.float32),
            "gripper_width": float(qpos[-2:].sum())}


def label_segments(seg: np.ndarray, groups: list[list[int]]) -> np.ndarray:
    """Per pixel, the index of the group holding its segmentation id, −1 for none (one table
    look-up instead of an ``isin`` pass per group: ≈ 3 ms less per 384² capture)."""
    seg = np.asarray(seg)
    top = max([int(seg.max(initial=0)), *(i for g in groups for i in g)]) + 1
    lut = np.full(top, -1, dtype=np.int16)
    for i, ids in enumerate(groups):
        lut[np.asarray(ids, dtype=np.int64)] = i
    return lut[seg]


def downsample(image: np.ndarray, size: int) -> np.ndarray:
    """(H, W, 3) uint8 → (size, size, 3) uint8 by the mean over (H/size × W/size) blocks (H, W
    multiples of size): the small wrist image the demos store and a policy gets alike."""
    h, w, c = image.shape
    if h % size or w % size:
        raise ValueError(f"image {h}×{w} is not a multiple of {size}")
    kh, kw = h // size, w // size
    n = kh * kw
    if n > 257:
        raise ValueError(f"{h}×{w} → {size}² averages {n} pixels a block; the uint16 sum holds at most 257")
    # Strided uint16 sums: ≈ 6× faster than a float mean over the block axes (5 → 0.8 ms at 384² → 128²),
    # and rounds half up, which equals np.round for the odd block sizes used here (3 × 3).
    total = np.zeros((size, size, c), np.uint16)
    for i in range(kh):
        for j in range(kw):
            total += image[i::kh, j::kw]
    return ((total + n // 2) // n).astype(np.uint8)


def observe_wrist_cloud(env, raw) -> dict:
    return wrist_cloud(env, capture(env, WRIST, rgb=True))


def wrist_cloud(env, cap: dict) -> dict:
    """The labelled wrist cloud from one wrist capture (``tasks.perception.capture``, with rgb)."""
    u = env.unwrapped
    labels = [*u.object_keys, "gripper"]
    label = label_segments(cap["seg"], [u.gripper_segmentation_ids() if k == "gripper" else u.segmentation_ids(k)
                                        for k in labels])
    keep = label >= 0
    grasped = next((k for k in u.object_keys if u.is_grasped(k)), None)
    out = {"points": cap["points"][keep], "rgb": cap["rgb"][keep], "label": label[keep], "labels": labels,
           "grasped": grasped, "T_ee_c": hand_eye(env).astype(np.float32)}
    if u.clutter:
        d_label = label_segments(cap["seg"], [[i] for i in u.distractor_segmentation_ids()])
        d_keep = d_label >= 0
        out["distractor_points"], out["distractor_label"] = cap["points"][d_keep], d_label[d_keep]
        n_look = len(u.clutter_lookalikes())  # the first distractors are the targets' look-alikes
        out["distractor_lookalike"] = np.array([i < n_look for i in u.active_distractors], bool)
    return out


def observe_object_poses(env, raw) -> dict:
    from tasks.geometry import pose_to_matrix
    from tasks.perception import intrinsic, object_in_camera

    u = env.unwrapped
    E = extrinsic_cv(env, WRIST)
    return {"objects": {k: object_in_camera(env, k) for k in u.object_keys},
            "distractors": [E @ pose_to_matrix(u.distractors[i].pose) for i in u.active_distractors] if u.clutter else [],
            "K": intrinsic(env, WRIST)}


def observe_wrist_rgb(env, raw) -> np.ndarray:
    return capture(env, WRIST, rgb=True)["image"]


def observe_wrist_rgb_small(env, raw) -> np.ndarray:
    return downsample(capture(env, WRIST, rgb=True)["image"], WRIST_IMAGE_SIZE)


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
    "wrist_rgb_small": observe_wrist_rgb_small,
    "object_poses": observe_object_poses,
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
