"""SID's geometry against the simulator, not only against itself (issue 5):

- reprojection of a wrist-camera frame under an EE perturbation matches rendering the wrist
  camera at the perturbed EE pose (Chamfer ≤ 5 mm after culling), on 20 frames of expert approaches;
- one executed field step on a static object moves the ground-truth T^c_obj to the predicted x';
- the segmentation-corruption model's erosion of a rendered segment by r px equals the renderer's
  own mask of it eroded by r px (experiments/dynamic_split/ found the teapot losing up to 2.5× its stated erosion).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from experiment_loader import load_experiment
from scipy.spatial import cKDTree

import tasks
from bench.observations import observe_proprio, observe_wrist_cloud
from sid.motion_field import camera_motion_for, ee_motion_for
from sid.probe import set_tcp_kinematic
from sid.reproject import camera_transform_for_ee_perturbation, ee_perturbation, reproject, sample_perturbations
from sid.se3 import apply_twist
from tasks.geometry import ee_pose_action, rotation_angle
from tasks.perception import WRIST, intrinsic, object_in_camera


def _target_points(env, key: str) -> np.ndarray:
    wc = observe_wrist_cloud(env, None)
    return wc["points"][wc["label"] == wc["labels"].index(key)].astype(np.float64)


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    return 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def test_reprojection_matches_rendering_at_the_perturbed_ee(pnp_env):
    env = pnp_env
    u = env.unwrapped
    rng = np.random.default_rng(5)
    info = tasks.get_task("pnp_box")
    K = intrinsic(env, WRIST)
    size = u.scene.sensors[WRIST].config.width
    errors = []
    for episode in range(4):
        env.reset(seed=100 + episode)
        expert = info.make_expert(env, replan=True)
        for step in range(25):  # the first stage's approach; a frame every 5 steps
            if step % 5 == 0:
                key = u.stages[0].object_key
                P = _target_points(env, key)
                T_ee_c = observe_wrist_cloud(env, None)["T_ee_c"].astype(np.float64)
                xi = sample_perturbations(1, 0.04, 0.26, 0.5, 1.0, rng)[0]  # in the ID range of SIDConfig
                T_aug = ee_perturbation(xi)
                state = u.get_state_dict()
                assert set_tcp_kinematic(env, u.tcp_pose() @ T_aug)
                rendered = _target_points(env, key)
                u.set_state_dict(state)
                moved, _, _ = reproject(P, np.zeros(len(P), int), [0], camera_transform_for_ee_perturbation(T_ee_c, T_aug),
                                        K, size, size, 0.01, 4.0)
                assert len(moved) > 100 and len(rendered) > 100
                errors.append(_chamfer(moved, rendered))
            env.step(expert.act())
    assert len(errors) == 20
    assert max(errors) <= 0.005, errors


def test_executed_field_step_moves_the_object_in_camera_to_x_next(pnp_env):
    env = pnp_env
    u = env.unwrapped
    env.reset(seed=3)
    key = u.stages[0].object_key
    for _ in range(5):  # settle at the look pose
        env.step(u.look_action())
    x = object_in_camera(env, key)
    T_ee_c = observe_wrist_cloud(env, None)["T_ee_c"].astype(np.float64)
    v = np.array([0.012, -0.008, 0.010, 0.03, -0.04, 0.05])  # a sliding step: ≈ 1.8 cm, 4°
    x_next = apply_twist(x, v, 1.0)
    ee = observe_proprio(env, None)["ee_pose"].astype(np.float64)
    target = ee @ ee_motion_for(camera_motion_for(x, x_next), T_ee_c)
    for _ in range(15):  # the pd_ee_pose controller converges on the held target
        env.step(ee_pose_action(target, 1.0))
    got = object_in_camera(env, key)
    assert np.linalg.norm(got[:3, 3] - x_next[:3, 3]) < 0.002
    assert np.rad2deg(rotation_angle(got[:3, :3].T @ x_next[:3, :3])) < 1.0


erosion_check = load_experiment("erosion_fix", "erosion_check")


def test_erosion_of_rendered_segments_matches_the_renderer_mask():
    env = gym.make("SID-PourWater-v0", placement="id")
    try:
        u = env.unwrapped
        env.reset(seed=0)  # the view experiments/dynamic_split/ measured: its teapot lost 2.5× the stated erosion
        for _ in range(5):
            env.step(u.look_action())
        segs, K, size = erosion_check.rendered_segments(env, list(u.object_keys))
    finally:
        env.close()
    for key, (pts, pix) in segs.items():
        assert len(pts) > 500 and len(pts) == len(pix)
        for r in (1, 2):
            a = erosion_check.erosion_agreement(pts, pix, K, size, r)
            assert a["agree"] > 0.995, (key, r, a)
            assert abs(a["kept"] - a["kept_true"]) < 0.005, (key, r, a)
