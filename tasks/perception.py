"""Camera captures on demand (rendering is the CPU bottleneck: capture only when a consumer needs it).

Camera frame convention: OpenCV (x right, y down, z forward), docs/design.md §4. SAPIEN's position
texture is in the camera's OpenGL frame (x right, y up, looking down −z), in millimetres as int16.
"""

from __future__ import annotations

import numpy as np

from tasks.geometry import inv, pose_to_matrix

WRIST = "hand_camera"
GLOBAL = "global_camera"
_GL_TO_CV = np.array([1.0, -1.0, -1.0], dtype=np.float32)


def _mm_to_cv_m(sel: np.ndarray) -> np.ndarray:
    """(N, ≥3) int16 GL-frame mm → (N, 3) float32 OpenCV-frame m, one column at a time: numpy's
    broadcast over a length-3 last axis took ≈ 3 ms for a 384² picture, this ≈ 0.5 ms."""
    out = np.empty((len(sel), 3), np.float32)
    for j in range(3):
        np.multiply(sel[:, j], np.float32(_GL_TO_CV[j] / 1000.0), out=out[:, j], casting="unsafe")
    return out


def capture(env, uid: str, rgb: bool = True) -> dict:
    """Render one camera and return its valid pixels as a cloud in the camera's OpenCV frame:
    ``points`` (N, 3) m, ``seg`` (N,) per-scene segmentation ids, ``rgb`` (N, 3) uint8 (if asked),
    and ``image`` (H, W, 3) when ``rgb``."""
    u = env.unwrapped
    u.scene.update_render(update_sensors=True, update_human_render_cameras=False)
    cam = u.scene.sensors[uid]
    cam.capture()
    if cam.config.shader_config.shader_pack == "minimal" and not u.scene.gpu_sim_enabled:
        # The CPU renderer's pictures as numpy, without ManiSkill's per-texture torch copies and
        # transforms (they were half of a 384² capture's time). minimal: xyz mm + seg as int16.
        sapien_cam = cam.camera._render_cameras[0]
        ps = sapien_cam.get_picture("PositionSegmentation").reshape(-1, 4)
        idx = np.flatnonzero(ps[:, 2] < 0)  # take() with indices is ≈ 10× faster than a boolean mask here
        sel = ps.take(idx, axis=0)
        out = {"points": _mm_to_cv_m(sel), "seg": sel[:, 3].astype(np.int32)}
        if rgb:
            color = sapien_cam.get_picture("Color")
            out["image"] = color[..., :3]
            out["rgb"] = color.reshape(-1, 4).take(idx, axis=0)[:, :3]
        return out
    obs = cam.get_obs(rgb=rgb, depth=False, position=True, segmentation=True)
    pos = obs["position"][0].cpu().numpy().reshape(-1, 3)
    seg = obs["segmentation"][0].cpu().numpy().reshape(-1)
    keep = pos[:, 2] < 0
    out = {"points": pos[keep].astype(np.float32) * (_GL_TO_CV / 1000.0), "seg": seg[keep].astype(np.int32)}
    if rgb:
        img = obs["rgb"][0].cpu().numpy()
        out["image"] = img
        out["rgb"] = img.reshape(-1, 3)[keep]
    return out


def extrinsic_cv(env, uid: str) -> np.ndarray:
    """World → camera (OpenCV) transform, 4×4."""
    cam = env.unwrapped.scene.sensors[uid]
    E = np.eye(4)
    E[:3, :] = cam.camera.get_extrinsic_matrix()[0].cpu().numpy()
    return E


def intrinsic(env, uid: str) -> np.ndarray:
    return env.unwrapped.scene.sensors[uid].camera.get_intrinsic_matrix()[0].cpu().numpy()


def hand_eye(env) -> np.ndarray:
    """T^{ee}_c: the wrist camera's (OpenCV) pose in the TCP frame, T^{ee}_c = (T^w_tcp)^{-1} (E_cv)^{-1}."""
    u = env.unwrapped
    return inv(pose_to_matrix(u.agent.tcp.pose)) @ inv(extrinsic_cv(env, WRIST))


def object_in_camera(env, key: str, uid: str = WRIST) -> np.ndarray:
    """Ground-truth T^c_obj of an object key (camera = OpenCV frame of ``uid``)."""
    return extrinsic_cv(env, uid) @ env.unwrapped.object_pose(key)


def segment_counts(env, uid: str = WRIST) -> dict[str, int]:
    """Pixels of each object key (and the gripper) visible in a camera right now."""
    u = env.unwrapped
    seg = capture(env, uid, rgb=False)["seg"]
    out = {k: int(np.isin(seg, u.segmentation_ids(k)).sum()) for k in u.object_keys}
    out["gripper"] = int(np.isin(seg, u.gripper_segmentation_ids()).sum())
    if u.clutter:
        out["distractors"] = int(np.isin(seg, u.distractor_segmentation_ids()).sum())
    return out
