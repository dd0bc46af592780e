"""The benchmark's robot: ManiSkill's Panda with a wrist camera, light visual meshes and an
end-effector-pose controller that counts its IK failures.

Why our own agent (docs/design.md §3): a capture with the shipped visuals costs ≈ 70 ms on a CPU
(lavapipe) because the RealSense mesh on ``camera_link`` has ≈ 425k triangles and the arm links
≈ 126k more. We swap in quadric-decimated copies (≤ 1000 faces per geometry) of the arm's visual meshes and a box for the
camera housing, generated once from the meshes ManiSkill ships (nothing is downloaded) into the
cache. Collision meshes are untouched, so physics is the same as ``panda_wristcam``; every camera
(wrist, global, video) still sees the whole arm.
"""

from __future__ import annotations

import hashlib
import os
import re
from copy import deepcopy
from pathlib import Path

import numpy as np
import sapien
import torch
from mani_skill import PACKAGE_ASSET_DIR
from mani_skill.agents.controllers.pd_ee_pose import (
    PDEEPoseController,
    PDEEPoseControllerConfig,
)
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda
from mani_skill.sensors.camera import CameraConfig
from scipy.spatial.transform import Rotation

WRIST_CAMERA_UID = "hand_camera"
WRIST_CAMERA_SIZE = 384  # ≥ 256²; 384² gives a 5 cm object ≥ 300 points at the look pose (cost barely grows)
WRIST_CAMERA_FOV = np.pi / 2
DECIMATE_FACES = 1000  # per visual mesh geometry; the links are smooth castings. 3000 → 1000 took the wrist
# capture from a median 12.8 to 10.9 ms along a pnp_box expert episode (a probe over 8 states);
# the 128² global image and the 384² wrist view look the same at these sizes
_SRC_URDF = Path(PACKAGE_ASSET_DIR) / "robots/panda/panda_v3.urdf"


def cache_dir() -> Path:
    """Root of the benchmark's cache (demos, checkpoints, generated assets); never in git."""
    return Path(os.environ.get("SID_BENCH_CACHE", Path.home() / ".cache" / "sid-bench"))


def _decimate_glb(src: Path, dst: Path, target_faces: int) -> None:
    import trimesh

    scene = trimesh.load(src, force="scene")
    out = trimesh.Scene()
    for name, geom in scene.geometry.items():
        colour = _mean_colour(geom)
        # glTF meshes split vertices along UV/normal seams: merge them first, or decimation
        # collapses an unconnected triangle soup into scattered fragments.
        geom = trimesh.Trimesh(geom.vertices, geom.faces, process=True)
        geom.merge_vertices(merge_tex=True, merge_norm=True)
        if len(geom.faces) > target_faces:
            geom = geom.simplify_quadric_decimation(face_count=target_faces)
        geom.visual = trimesh.visual.ColorVisuals(geom, face_colors=colour)
        for node in scene.graph.geometry_nodes.get(name, [name]):
            transform = scene.graph.get(node)[0] if node in scene.graph.nodes else np.eye(4)
            out.add_geometry(geom, node_name=node, geom_name=name, transform=transform)
    tmp = dst.with_suffix(".tmp.glb")
    out.export(tmp)
    tmp.replace(dst)


def _mean_colour(geom) -> np.ndarray:
    try:
        mat = geom.visual.material
        c = getattr(mat, "baseColorFactor", None)
        if c is None:
            c = getattr(mat, "main_color", None)
        if c is not None:
            return np.asarray(c, dtype=np.uint8)
    except AttributeError:
        pass
    return np.array([230, 230, 230, 255], dtype=np.uint8)


def light_urdf_path() -> Path:
    """Path of the Panda URDF with decimated visuals; generated on first use (seconds)."""
    src_text = _SRC_URDF.read_text()
    key = hashlib.sha1((src_text + str(DECIMATE_FACES)).encode()).hexdigest()[:10]
    out_dir = cache_dir() / "assets" / f"panda_light_{key}"
    urdf = out_dir / "panda_light.urdf"
    if urdf.exists():
        return urdf
    out_dir.mkdir(parents=True, exist_ok=True)
    base = _SRC_URDF.parent

    def visual_sub(match: re.Match) -> str:
        rel = match.group(1)
        if rel.endswith(".glb") and "/visual/" in rel:
            dst = out_dir / Path(rel).name
            if not dst.exists():
                _decimate_glb(base / rel, dst, DECIMATE_FACES)
            return f'<mesh filename="{dst}"/>'
        return f'<mesh filename="{base / rel}"/>'

    text = re.sub(r'<mesh filename="([^"]+)"\s*/>', visual_sub, src_text)
    # The RealSense housing (425k triangles) becomes the box its collision shape already is
    # (behind the optical centre, so it never occludes the camera).
    text = re.sub(
        r'<origin rpy="1.5707963267948966 0 1.5707963267948966" xyz="0 -0.02 0"/>\s*'
        r'<geometry>\s*<mesh filename="[^"]*d415\.stl"\s*/>\s*</geometry>',
        '<origin rpy="0 0 0" xyz="-0.0125 -0.02 0"/><geometry>'
        '<box size="0.02005 0.099 0.023"/></geometry>',
        text,
    )
    tmp = urdf.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(urdf)
    return urdf



IK_POS_TOL = 0.005  # m: an IK answer further than this from its target counts as a failure
IK_ROT_TOL = np.deg2rad(2.0)


def solve_ik(pmodel, link_index: int, T_target: np.ndarray, q0: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, q_rest: np.ndarray, n_arm: int = 7, iters: int = 40,
             damping: float = 0.02, null_gain: float = 0.05) -> tuple[np.ndarray, bool]:
    """Damped least squares IK within the joint limits, with a null-space pull toward ``q_rest``.

    ``T_target`` is the link's pose in the articulation's root frame. Returns (arm qpos, ok): when
    the target is out of reach, the nearest configuration found within the limits and ``ok=False``.
    ManiSkill's CPU ``pd_ee_pose`` IK (pinocchio CLIK) ignores joint limits; on this arm that drives
    joints 2/3 into their limits on horizontal approaches, after which the arm never recovers.
    """
    q = np.asarray(q0, dtype=np.float64).copy()
    lo, hi = lower[:n_arm] + 1e-3, upper[:n_arm] - 1e-3
    p_t, R_t = T_target[:3, 3], T_target[:3, :3]
    best, best_err = q[:n_arm].copy(), np.inf
    for _ in range(iters):
        pmodel.compute_forward_kinematics(q)
        pose = pmodel.get_link_pose(link_index)
        R = Rotation.from_quat(np.asarray(pose.q)[[1, 2, 3, 0]]).as_matrix()
        p = np.asarray(pose.p, dtype=np.float64)
        e = np.concatenate([p_t - p, Rotation.from_matrix(R_t @ R.T).as_rotvec()])
        err = np.linalg.norm(e[:3]) + 0.1 * np.linalg.norm(e[3:])
        if err < best_err:
            best, best_err = q[:n_arm].copy(), err
        if np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3:
            break
        pmodel.compute_full_jacobian(q)
        J = pmodel.get_link_jacobian(link_index, local=False)[:, :n_arm]
        # SAPIEN's spatial Jacobian: the linear rows are the velocity of the frame origin point;
        # shift them to the link's origin p: v_p = v_O + ω × p.
        Jp = J[:3] - _skew(p) @ J[3:]
        Jf = np.vstack([Jp, J[3:]])
        JJt = Jf @ Jf.T + damping**2 * np.eye(6)
        dq = Jf.T @ np.linalg.solve(JJt, e)
        null = np.eye(n_arm) - np.linalg.pinv(Jf) @ Jf
        dq += null @ (null_gain * (q_rest[:n_arm] - q[:n_arm]))
        n = np.linalg.norm(dq)
        if n > 0.3:
            dq *= 0.3 / n
        q[:n_arm] = np.clip(q[:n_arm] + dq, lo, hi)
    pmodel.compute_forward_kinematics(np.concatenate([best, q[n_arm:]]))
    pose = pmodel.get_link_pose(link_index)
    R = Rotation.from_quat(np.asarray(pose.q)[[1, 2, 3, 0]]).as_matrix()
    ok = (np.linalg.norm(p_t - np.asarray(pose.p)) < IK_POS_TOL
          and np.linalg.norm(Rotation.from_matrix(R_t @ R.T).as_rotvec()) < IK_ROT_TOL)
    return best, bool(ok)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


class CountingPDEEPoseController(PDEEPoseController):
    """``pd_ee_pose`` (absolute target in the root frame) with a joint-limit-aware IK.

    An unreachable target moves the arm to the nearest reachable configuration and is counted in
    ``ik_failures`` (ManiSkill's controller holds the joints silently instead).
    """

    ik_failures: int = 0
    q_rest: np.ndarray | None = None

    def reset(self):
        super().reset()
        self.ik_failures = 0

    def set_action(self, action):
        action = self._preprocess_action(action)
        self._step = 0
        self._start_qpos = self.qpos
        self._target_pose = self.compute_target_pose(self.ee_pose_at_base, action)
        kin = self.kinematics
        q_full = self.articulation.get_qpos()[0].cpu().numpy().astype(np.float64)
        limits = self.articulation.get_qlimits()[0].cpu().numpy()
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(self._target_pose.q[0].cpu().numpy()[[1, 2, 3, 0]]).as_matrix()
        T[:3, 3] = self._target_pose.p[0].cpu().numpy()
        q_rest = self.q_rest if self.q_rest is not None else q_full
        q_arm, ok = solve_ik(kin.pmodel, kin.end_link_idx, T, q_full, limits[:, 0], limits[:, 1], q_rest)
        if not ok:  # a local solve can stall against a joint limit: restart from the rest posture
            q_alt, ok = solve_ik(kin.pmodel, kin.end_link_idx, T, q_rest, limits[:, 0], limits[:, 1], q_rest, iters=100)
            if ok:
                q_arm = q_alt
        if not ok:
            self.ik_failures += 1
        self._target_qpos = torch.tensor(q_arm[None], dtype=torch.float32, device=self.device)
        if self.config.interpolate:
            self._step_size = (self._target_qpos - self._start_qpos) / self._sim_steps
        else:
            self.set_drive_targets(self._target_qpos)


class CountingPDEEPoseControllerConfig(PDEEPoseControllerConfig):
    controller_cls = CountingPDEEPoseController


@register_agent()
class PandaSID(Panda):
    """Panda + 2-finger gripper + wrist RGB-D camera on ``camera_link`` (256², fov 90°)."""

    uid = "panda_sid"

    def __init__(self, *args, **kwargs):
        self.urdf_path = str(light_urdf_path())
        super().__init__(*args, **kwargs)

    @property
    def _sensor_configs(self):
        return [
            CameraConfig(
                uid=WRIST_CAMERA_UID,
                pose=sapien.Pose(),
                width=WRIST_CAMERA_SIZE,
                height=WRIST_CAMERA_SIZE,
                fov=WRIST_CAMERA_FOV,
                near=0.01,
                far=4.0,
                mount=self.robot.links_map["camera_link"],
            )
        ]

    @property
    def _controller_configs(self):
        configs = super()._controller_configs
        ee = configs["pd_ee_pose"]["arm"]
        counting = CountingPDEEPoseControllerConfig(**{
            f: getattr(ee, f) for f in ee.__dataclass_fields__ if f != "controller_cls"
        })
        configs["pd_ee_pose"] = dict(arm=counting, gripper=deepcopy(configs["pd_ee_pose"]["gripper"]))
        return configs

    @property
    def ik_failures(self) -> int:
        arm = self.controller.controllers.get("arm")
        return int(getattr(arm, "ik_failures", 0))

    def gripper_width(self) -> torch.Tensor:
        """Distance between the two finger pads (m), batched."""
        return self.robot.get_qpos()[:, -2:].sum(-1)
