"""The ``icp`` pose estimator (issue 5): the registration's geometry on synthetic clouds, and the
object models and the estimator against the simulator's rendering."""

from __future__ import annotations

import numpy as np
import pytest
import sapien
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bench.contract import EpisodeContext
from bench.object_model import object_model
from bench.observations import observe_object_poses, observe_proprio, observe_wrist_cloud
from sid.perception import Canonicaliser, IcpModel, IcpPose
from sid.registration import global_fit, icp, rigid_fit, rotation_hypotheses
from tasks.geometry import inv, rotation_angle, transform_points
from tasks.primitives import Shape, ShapeSet


def _T(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _l_shape() -> np.ndarray:
    """An object without symmetries: a 10 × 4 × 3 cm slab and a 3 × 3 × 6 cm post on one end."""
    s = ShapeSet([Shape("box", sapien.Pose(p=[0.0, 0.0, 0.015]), (0.05, 0.02, 0.015)),
                  Shape("box", sapien.Pose(p=[0.035, 0.0, 0.06]), (0.015, 0.015, 0.03))])
    return s.surface_points(8000)


def _seen(model: np.ndarray, T_c_obj: np.ndarray) -> np.ndarray:
    """A partial view: the model points in the camera frame on the camera's side of the object."""
    pts = transform_points(T_c_obj, model)
    return pts[pts[:, 2] < np.median(pts[:, 2])]


def test_rigid_fit_recovers_a_transform_and_its_upright_form_turns_about_z_only():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(50, 3))
    T = _T(Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix(), [0.1, -0.2, 0.05])
    Q = transform_points(T, P)
    assert np.allclose(rigid_fit(P, Q), T, atol=1e-9)
    Tz = _T(Rotation.from_euler("z", 0.7).as_matrix(), [0.02, 0.01, -0.03])
    Tu = rigid_fit(P, transform_points(Tz, P), upright=True)
    assert np.allclose(Tu, Tz, atol=1e-9)
    # a tilted target: the upright fit keeps z fixed (no tilt) where the free fit follows it
    tilt = _T(Rotation.from_rotvec([0.4, 0.0, 0.0]).as_matrix(), [0, 0, 0])
    assert np.allclose(rigid_fit(P, transform_points(tilt, P), upright=True)[:3, 2], [0, 0, 1])


def test_rotation_hypotheses_put_the_object_z_along_up():
    up = np.array([0.2, -0.5, -0.8])
    up /= np.linalg.norm(up)
    R = rotation_hypotheses(24, up)
    assert R.shape == (24, 3, 3)
    assert np.allclose(R[:, :, 2], up, atol=1e-9)  # object z → camera frame = up
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    assert len({round(float(np.arctan2(r[0, 0], r[1, 0])), 3) for r in R}) == 24  # distinct yaws
    assert rotation_hypotheses(10).shape == (10, 3, 3)  # no prior: spread over SO(3)


def test_icp_converges_from_an_offset_and_global_fit_needs_no_initial_pose():
    model = _l_shape()
    tree = cKDTree(model)
    up = np.array([0.0, 0.6, -0.8])
    R_c_obj = rotation_hypotheses(1, up)[0] @ Rotation.from_euler("z", 2.1).as_matrix()
    T = _T(R_c_obj, [0.03, -0.02, 0.35])
    seg = _seen(model, T)
    start = inv(T) @ _T(Rotation.from_rotvec([0, 0, 0.15]).as_matrix(), [0.015, -0.01, 0.005])
    fit = icp(tree, model, seg, start, ((20, 0.03), (20, 0.01), (10, 0.005)))
    assert np.linalg.norm(inv(fit.A)[:3, 3] - T[:3, 3]) < 1e-3
    assert rotation_angle(inv(fit.A)[:3, :3].T @ T[:3, :3]) < np.deg2rad(0.5)
    assert fit.fitness > 0.98
    m = IcpModel()
    g = global_fit(tree, model, seg, rotation_hypotheses(m.n_hypotheses, up), m.coarse, m.fine, upright=True)
    assert np.linalg.norm(inv(g.A)[:3, 3] - T[:3, 3]) < 2e-3
    assert rotation_angle(inv(g.A)[:3, :3].T @ T[:3, :3]) < np.deg2rad(1.0)
    # a wrong pose scores worse: 3 cm along the slab, most of the view is off the model
    bad = icp(tree, model, seg, inv(T) @ _T(np.eye(3), [0.0, 0.0, 0.03]), ((0, 0.005),))
    assert bad.fitness < 0.7


def test_icp_estimator_tracks_and_drops_out_below_its_point_count():
    model = _l_shape()
    est = IcpPose(IcpModel(), lambda key, n: model, np.random.default_rng(0))
    up = np.array([0.0, 0.0, -1.0])
    T = _T(rotation_hypotheses(1, up)[0] @ Rotation.from_euler("z", -0.6).as_matrix(), [0.0, 0.01, 0.3])
    x, score = est("part", _seen(model, T), up)
    assert score > 0.95 and np.linalg.norm(x[:3, 3] - T[:3, 3]) < 2e-3
    T2 = _T(T[:3, :3] @ Rotation.from_euler("z", 0.05).as_matrix(), T[:3, 3] + [0.004, -0.003, 0.0])
    x2, _ = est("part", _seen(model, T2), up)
    assert est.events["icp_registrations"] == 1  # the second query tracked
    assert np.linalg.norm(x2[:3, 3] - T2[:3, 3]) < 2e-3
    assert est("part", _seen(model, T2)[:10], up) == (None, 0.0)


def test_canonicaliser_refuses_icp_without_object_models():
    with pytest.raises(ValueError, match="object models"):
        Canonicaliser({}, False, np.random.default_rng(0), "icp")
    with pytest.raises(RuntimeError, match="no env"):
        EpisodeContext("pnp_box", "id", "id", 0, 1, None).object_model("box")


def _segment(env, key: str) -> np.ndarray:
    wc = observe_wrist_cloud(env, None)
    return wc["points"][wc["label"] == wc["labels"].index(key)].astype(np.float64)


def test_box_model_includes_its_flap_in_the_current_joint_pose(pnp_env):
    pnp_env.reset(seed=3, options={"episode_index": 0})
    u = pnp_env.unwrapped
    for open_ in (False, True):
        if open_:  # swing the flap open: the model's flap points move with it
            closed = object_model(pnp_env, "box")
            u.box.set_qpos(u.box.get_qpos() * 0 + 1.4)
            u.scene.step()
            assert cKDTree(closed).query(object_model(pnp_env, "box"))[0].max() > 0.02
        seg = transform_points(inv(observe_object_poses(pnp_env, None)["objects"]["box"]), _segment(pnp_env, "box"))
        d, _ = cKDTree(object_model(pnp_env, "box", 16384)).query(seg)
        assert np.percentile(d, 95) < 0.005, open_
    # the body's shapes alone (the task's model_points) leave the closed flap out
    pnp_env.reset(seed=3, options={"episode_index": 0})
    seg = transform_points(inv(observe_object_poses(pnp_env, None)["objects"]["box"]), _segment(pnp_env, "box"))
    assert np.median(cKDTree(u.model_points("box", 16384)).query(seg)[0]) > 0.01


def test_icp_canonicaliser_finds_the_pick_object_in_a_rendered_view(pnp_env):
    pnp_env.reset(seed=3, options={"episode_index": 1})
    ctx = EpisodeContext("pnp_box", "id", "id", 1, 3, pnp_env)
    canon = Canonicaliser({}, False, np.random.default_rng(0), "icp", models=ctx.object_model)
    obs = {"wrist_cloud": observe_wrist_cloud(pnp_env, None), "object_poses": observe_object_poses(pnp_env, None),
           "proprio": observe_proprio(pnp_env, None)}
    c = canon(obs, "object")
    T = obs["object_poses"]["objects"]["object"]
    assert c.score > 0.9
    assert np.linalg.norm(c.x[:3, 3] - T[:3, 3]) < 0.005  # a cube: its rotation is ambiguous, its origin is not
    assert abs(c.x[:3, 2] @ T[:3, 2]) > 0.99  # upright
    stats = canon.pose_error_stats()
    assert stats["pose_queries"] == 1 and stats["pose_err_mm_median"] < 5
