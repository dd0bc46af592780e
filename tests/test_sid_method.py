"""SID's learning and inference pieces: augmentation consistency, flow-matching integration, the
closed-loop router, the pipeline's state machine, the perception models, and a smoke training with
a checkpoint round trip."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from bench.object_model import lookalike_targets
from sid.configuration_sid import SIDConfig
from sid.data import TERM_DIM, Augmenter, Frames, StageSegment, close_steps, grasp_odometry, held_at_start
from sid.method import SIDClosed, SIDOpen
from sid.modeling_sid import SIDPolicyNet, euler_integrate
from sid.perception import (
    Canonical,
    Canonicaliser,
    CorruptionModel,
    NoisyOracleModel,
    NoisyOraclePose,
    SegmentCorruptor,
    erode_segment,
    points_near,
    segment_pixels,
)
from sid.pipeline import SIDController, route
from sid.reproject import ee_perturbation, perturbation_magnitude
from sid.training import flow_weight
from tasks.geometry import inv, rot6d, rot6d_to_matrix, so3_exp, transform_points

K = np.array([[192.0, 0, 192.0], [0, 192.0, 192.0], [0, 0, 1]])


def _pose(R=np.eye(3), p=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _synthetic_frames(T: int = 30) -> tuple[Frames, np.ndarray, np.ndarray, np.ndarray]:
    """One demo approaching a static world point: EE poses, T_ee_c, the point."""
    rng = np.random.default_rng(0)
    T_ee_c = _pose(so3_exp([0.05, -0.1, 0.02]), (0.05, 0.0, 0.02))
    down = so3_exp([np.pi, 0.0, 0.0])  # looking down at the table
    ee = np.stack([_pose(so3_exp(rng.normal(0, 0.05, 3)) @ down, (0.3 + 0.002 * t, 0.01 * np.sin(t / 5), 0.4 - 0.004 * t))
                   for t in range(T + 1)])
    obj_w = np.array([0.38, 0.0, 0.0])
    cam = ee[:T] @ T_ee_c
    target = np.stack([np.repeat(transform_points(inv(c), obj_w[None]), 8, axis=0) for c in cam]).astype(np.float32)
    actions = inv(ee[:T]) @ ee[1:]
    grip = np.where(np.arange(T) >= 24, -1.0, 1.0)  # the gripper closes at step 24, after the approach
    frames = Frames(target=target, target_ok=np.ones(T, bool), hand=np.zeros((T, 2, 8, 3), np.float32),
                    hand_ok=np.array([[True, False]] * T), width=np.full(T, 0.08, np.float32),
                    task=np.zeros(T, np.int64), t=np.arange(T), close=close_steps(grip, 0, T - 1),
                    seg=np.zeros(T, np.int64), segments=[StageSegment(0, 0, 0, 20, T - 1)], actions=[actions],
                    ee=[ee[:T]], grip_cmd=[grip],
                    T_ee_c=[T_ee_c], obj_in_cam=[np.zeros((T, 1, 4, 4))], first_counts=[np.array([8, 8])],
                    labels=["obj", "gripper"], stage_keys=["obj"])
    return frames, ee, T_ee_c, obj_w


def test_augmented_batch_is_action_observation_consistent():
    """On paper, with the paper's relabelling (κ = 1; with κ < 1 the consistency holds through a
    tracking arm: the next test)."""
    frames, ee, T_ee_c, obj_w = _synthetic_frames()
    cfg = replace(SIDConfig(), horizon=4, n_target_points=8, n_hand_points=4, tracking_gain=1.0)
    aug = Augmenter(frames, cfg, K, 384, 0.01, 4.0, np.random.default_rng(1))
    b = aug.id_batch(64)
    for i, t in enumerate(b["rows"]):
        T_aug = b["T_aug"][i]  # perturbations at steps t .. t+H (clamped at the segment's end)
        # the observation is the static point seen from the camera on the perturbed EE
        cam_aug = ee[t] @ T_aug[0] @ T_ee_c
        seen = transform_points(inv(cam_aug), obj_w[None])[0]
        pts, mask = b["points"][i], b["mask"][i]
        assert mask[:8].all() and np.allclose(pts[:8, :3], seen, atol=1e-5) and (pts[:8, 3] == 1).all()
        # executing the first augmented action from the perturbed EE lands on the next perturbed EE
        a = b["action"][i, 0]
        A = _pose(rot6d_to_matrix(a[3:9].astype(np.float64)), a[:3])
        if t + 1 <= frames.segments[0].end:
            assert np.allclose(ee[t] @ T_aug[0] @ A, ee[t + 1] @ T_aug[1], atol=1e-5)
        # the progress input is the perturbed EE's motion since the close at step 24, zero before it
        if t > 24:
            assert np.allclose(b["progress"][i], grasp_odometry(ee[24], ee[t] @ T_aug[0], t - 24), atol=1e-6)
        else:
            assert (b["progress"][i] == 0).all()
    assert (b["rows"] > 24).any() and (b["rows"] <= 24).any()
    # after the approach segment the decaying perturbation is the identity: the demo itself
    late = b["rows"] > frames.segments[0].reach_end
    assert late.any() and np.allclose(b["T_aug"][late][:, 0], np.eye(4), atol=1e-12)
    # the termination target is a step at the segment's end; steps past it are padding, where only
    # the termination dimension is supervised
    end = frames.segments[0].end
    w = flow_weight(torch.as_tensor(b["pad"]))
    for i, t in enumerate(b["rows"]):
        steps = t + np.arange(cfg.horizon)
        assert np.array_equal(b["pad"][i], steps > end)
        assert np.array_equal(b["action"][i, :, TERM_DIM], (steps >= end).astype(np.float32))
        assert (w[i, :, TERM_DIM] == 1).all() and torch.equal(w[i, :, 0] == 1, torch.as_tensor(steps <= end))
    assert (b["rows"] + cfg.horizon > end).any() and (b["rows"] + cfg.horizon <= end).any()
    spike = Augmenter(frames, replace(cfg, term_target="spike"), K, 384, 0.01, 4.0, np.random.default_rng(1)).id_batch(64)
    for i, t in enumerate(spike["rows"]):
        assert np.array_equal(spike["action"][i, :, TERM_DIM], (t + np.arange(cfg.horizon) == end).astype(np.float32))
    assert (flow_weight(torch.as_tensor(spike["pad"]), "spike")[..., TERM_DIM] == (~torch.as_tensor(spike["pad"])).float()).all()


def _tracked_path(start: np.ndarray, labels: np.ndarray, kappa: float) -> np.ndarray:
    """Positions of an arm that realises κ of each measured-relative target (a first-order tracker)."""
    x, out = start.copy(), [start.copy()]
    for a in labels:
        x[:3, 3] += kappa * (x[:3, :3] @ a[:3])  # target = x · a, orientation constant
        out.append(x.copy())
    return np.stack(out)


def test_tracking_gain_relabelling_lands_a_lagging_arm_on_the_augmented_path():
    """With κ the labels are commands for an arm that realises κ of a target change a step: tracked
    from the perturbed state they follow ee(t+i)·T_aug(t+i); the paper's relabelling (κ = 1) lags."""
    kappa, T = 0.4, 30
    R = so3_exp([np.pi, 0.0, 0.0])
    ee = [_pose(R, (0.3, 0.0, 0.4))]
    cmd = [_pose(R, (0.3 + 0.004 * t, 0.01 * np.sin(t / 5), 0.4 - 0.006 * t)) for t in range(1, T + 1)]
    for t in range(T - 1):  # the demo itself was tracked by the same arm
        ee.append(_pose(R, ee[-1][:3, 3] + kappa * (cmd[t][:3, 3] - ee[-1][:3, 3])))
    ee = np.stack(ee)
    frames, _, T_ee_c, _ = _synthetic_frames(T)
    frames.ee[0], frames.actions[0] = ee, inv(ee) @ np.stack(cmd[:T])
    cfg = replace(SIDConfig(), horizon=6, n_target_points=8, n_hand_points=4, id_max_rot=0.0)
    errs = {}
    for k in (kappa, 1.0):
        b = Augmenter(frames, replace(cfg, tracking_gain=k), K, 384, 0.01, 4.0, np.random.default_rng(5)).id_batch(64)
        err = []
        for i, t in enumerate(b["rows"]):
            n = min(cfg.horizon, frames.segments[0].end - t)
            x = _tracked_path(ee[t] @ b["T_aug"][i, 0], b["action"][i, :n, :3].astype(np.float64), kappa)[:, :3, 3]
            want = np.stack([(ee[t + j] @ b["T_aug"][i, j])[:3, 3] for j in range(n + 1)])
            err.append(np.abs(x - want).max())
        errs[k] = max(err)
    assert errs[kappa] < 1e-5  # float32 labels
    assert errs[1.0] > 1e-3  # the paper's labels, tracked by this arm, fall behind the decay


def test_in_hand_augmentation_keeps_the_held_object_on_the_demo_path():
    frames, ee, T_ee_c, obj_w = _synthetic_frames()
    held_ee = np.array([[0.01 * i, -0.005 * i, 0.1 + 0.003 * i] for i in range(8)])  # in the EE frame
    held_cam = transform_points(inv(T_ee_c), held_ee).astype(np.float32)  # rigid in the hand: fixed in the camera
    frames.hand[:, 1] = held_cam
    frames.hand_ok[:, 1] = True  # held from the stage's first frame on
    frames.grip_cmd[0][:] = -1.0
    frames.close[:] = -1
    assert held_at_start(frames).tolist() == [True]
    cfg = replace(SIDConfig(), horizon=4, n_target_points=8, n_hand_points=4, in_hand_max_trans=0.02, in_hand_max_rot=0.35,
                  tracking_gain=1.0)  # composed on paper: the paper's relabelling
    b = Augmenter(frames, cfg, K, 384, 0.01, 4.0, np.random.default_rng(3)).id_batch(64)
    D = b["T_in_hand"]
    offset = np.array([perturbation_magnitude(d, cfg.in_hand_max_trans, cfg.in_hand_max_rot) for d in D])
    assert (offset <= 1 + 1e-9).all() and (offset > 0.05).sum() > 32  # the demo itself (Δ = I) is 1 of 101 trajectories
    for i, t in enumerate(b["rows"]):
        T_aug = b["T_aug"][i]
        # the held object stays where the demo had it in the world; the EE holding it sits at ee·Δ
        world = transform_points(ee[t] @ T_ee_c, held_cam.astype(np.float64))
        seen = transform_points(inv(ee[t] @ D[i] @ T_ee_c), world)
        assert all(np.isclose(seen, q, atol=1e-5).all(1).any() for q in b["points"][i, 12:16, :3])
        assert (b["points"][i, 8:12, :3] == 0).all()  # the gripper's points stay
        assert b["mask"][i, 12:16].all() and (b["points"][i, 8:16, 3] == 0).all()
        # the target reprojects by Δ·T_aug(t) (the stage's static world point seen from the perturbed EE)
        tgt = transform_points(inv(ee[t] @ T_aug[0] @ T_ee_c), obj_w[None])[0]
        valid = b["mask"][i, :8]
        assert np.allclose(b["points"][i, :8][valid, :3], tgt, atol=1e-5)
        # the chunk carries the offset EE along the demo's path: ee(t)·Δ·T_aug(t) → ee(t+1)·Δ·T_aug(t+1)
        a = b["action"][i, 0]
        A = _pose(rot6d_to_matrix(a[3:9].astype(np.float64)), a[:3])
        if t + 1 <= frames.segments[0].end:
            assert np.allclose(ee[t] @ T_aug[0] @ A, ee[t + 1] @ T_aug[1], atol=1e-5)
        if t > frames.segments[0].reach_end:  # the decaying perturbation is gone, the in-hand offset is not
            assert np.allclose(T_aug[0], D[i], atol=1e-12)
    # off (the default) or without a held object at the stage's start: no offset
    assert np.allclose(Augmenter(frames, replace(cfg, in_hand_max_trans=0.0, in_hand_max_rot=0.0), K, 384, 0.01, 4.0,
                                 np.random.default_rng(3)).id_batch(16)["T_in_hand"], np.eye(4))
    frames.hand_ok[0, 1] = False
    assert np.allclose(Augmenter(frames, cfg, K, 384, 0.01, 4.0, np.random.default_rng(3)).id_batch(16)["T_in_hand"], np.eye(4))
    assert "in_hand_max_rot" not in SIDConfig().train_dict() and "in_hand_max_rot" in cfg.train_dict()


def test_ood_negatives_move_the_target_beyond_the_id_range():
    frames, ee, T_ee_c, obj_w = _synthetic_frames()
    cfg = replace(SIDConfig(), horizon=4, n_target_points=8, n_hand_points=4)
    aug = Augmenter(frames, cfg, K, 384, 0.01, 4.0, np.random.default_rng(2))
    ob = aug.ood_batch(32)
    assert ob["points"].shape == (32, 16, 4)
    for i, t in enumerate(ob["rows"]):
        T_aug = ob["T_aug"][i]
        assert perturbation_magnitude(T_aug, cfg.id_max_trans, cfg.id_max_rot) >= cfg.ood_outer[0] - 1e-9
        seen = transform_points(inv(ee[t] @ T_aug @ T_ee_c), obj_w[None])[0]
        valid = ob["mask"][i, :8]
        assert np.allclose(ob["points"][i, :8][valid, :3], seen, atol=1e-5)  # the target moved, culled if out of view
        assert (ob["points"][i, 8:, :3] == 0).all()  # the hand's points stay


def test_close_steps_and_grasp_odometry():
    g = np.array([1, 1, -1, -1, 1, -1, -1], float)
    assert close_steps(g, 0, 6).tolist() == [-1, -1, -1, 2, 2, 2, 5]  # the last close before t; a re-open keeps it
    assert close_steps(g, 2, 6).tolist() == [-1, -1, -1, -1, 5]  # closed since before the stage: no close in it
    assert (grasp_odometry(None, _pose(p=(1, 2, 3))) == 0).all()
    T_close = _pose(so3_exp([0.0, 0.0, np.pi / 2]), (0.3, 0.1, 0.2))
    lift = T_close @ _pose(so3_exp([0.1, 0.0, 0.0]), (0.0, 0.0, -0.05))  # 5 cm back along the hand's z, tilted
    o = grasp_odometry(T_close, lift)
    assert o[0] == 1 and np.allclose(o[1:4], [0, 0, -0.5], atol=1e-6)  # in the hand's own frame, / 10 cm
    R = rot6d_to_matrix(o[4:10].astype(np.float64) + rot6d(np.eye(3)))
    assert np.allclose(R, so3_exp([0.1, 0.0, 0.0]), atol=1e-6)
    # placement-invariant: the same hand motion after a different grasp pose gives the same input
    W = _pose(so3_exp([0.3, -0.2, 1.0]), (-0.2, 0.4, 0.1))
    assert np.allclose(grasp_odometry(W @ T_close, W @ lift), o, atol=1e-6)
    assert o[10] == 0 and grasp_odometry(T_close, lift, 10)[10] == 0.5  # steps since the close / 20 ...
    assert grasp_odometry(T_close, lift, 41)[10] == grasp_odometry(T_close, lift, 400)[10] == 2.0  # ... saturating


def test_euler_integration_of_known_fields():
    a0 = torch.randn(5, 3, 2)
    c = torch.randn(5, 3, 2)
    assert torch.allclose(euler_integrate(lambda a, t: c, a0, 7), a0 + c, atol=1e-6)  # constant: exact
    out = euler_integrate(lambda a, t: -a, a0, 2000)  # dA/dτ = −A: A(1) = A(0)/e
    assert torch.allclose(out, a0 * np.exp(-1.0), atol=1e-3)
    # the linear path's velocity (A − A⁰) integrates to the data chunk from its base sample
    A = torch.randn(5, 3, 2)
    assert torch.allclose(euler_integrate(lambda a, t: A - a0, a0, 10), A, atol=1e-5)


def test_router_takes_each_branch():
    cfg = SIDConfig()
    assert route(0.9, True, 0.9, False, cfg, 0) == "policy"
    assert route(0.1, True, 0.9, False, cfg, 0) == "field"
    assert route(0.1, True, 0.1, False, cfg, 0) == "recovery"
    assert route(0.1, False, 0.0, False, cfg, 0) == "recovery"
    assert route(0.1, True, 0.1, True, cfg, 0) == "policy"  # the field is refused for a grasped key
    assert route(0.1, True, 0.9, False, cfg, 0, slid=True) == "policy"  # just converged: run the policy
    assert route(0.1, True, 0.1, False, cfg, cfg.max_recoveries) == "field"  # recoveries spent
    assert route(0.1, False, 0.0, False, cfg, cfg.max_recoveries) == "policy"


class _Script:
    """Fake perception / field / policy for the state machine."""

    def __init__(self, field_norms, p_ids, terms):
        self.field_norms, self.p_ids, self.terms = list(field_norms), list(p_ids), list(terms)
        self.log, self.progress = [], []
        self.ended = False

    def canon(self, obs, key):
        return Canonical(np.zeros((10, 3)), np.zeros((10, 3)), np.eye(4) @ _pose(p=(0, 0, 0.3)), 0.9, False)

    def field(self, x, stage):
        self.log.append(("field", stage))
        n = self.field_norms.pop(0) if self.field_norms else 0.0
        return np.array([n, 0, 0, 0, 0, 0])

    def policy(self, c, width, stage, progress):
        self.log.append(("policy", stage))
        self.progress.append(progress)
        chunk = np.zeros((16, 11))
        chunk[:, 3], chunk[:, 7], chunk[:, 9] = 1.0, 1.0, 1.0  # identity rot6d, gripper open
        if self.ended:  # the query after a chunk that planned the end: the stage is done now
            chunk[:, 10], self.ended = 1.0, False
        elif self.terms and self.terms.pop(0):
            chunk[2:, 10], self.ended = 1.0, True  # the end planned 2 steps ahead (the step target)
        return chunk

    def p_id(self, c, width, stage, progress):
        return self.p_ids.pop(0) if self.p_ids else 0.9


def _obs(ee):
    return {"proprio": {"ee_pose": ee, "gripper_width": 0.08}, "wrist_cloud": {"T_ee_c": np.eye(4)}}


def test_open_loop_slides_then_runs_the_policy_then_returns_between_stages():
    cfg = SIDConfig()
    s = _Script(field_norms=[1.0, 0.5, 0.01], p_ids=[], terms=[False, True, True])
    ctrl = SIDController(cfg, False, ["a", "b"], s.canon, s.field, s.policy, s.p_id)
    ee = _pose(p=(0.3, 0.0, 0.4))
    outs = [ctrl.act(_obs(ee)) for _ in range(25)]
    kinds = [k for k, _ in s.log]
    assert kinds[:3] == ["field"] * 3 and kinds[3] == "policy"  # field until ‖f‖ < ε_field, then the policy
    assert ctrl.stats.handovers[0] == [0, 0.01]  # the handover is recorded with its stage and ‖f‖
    assert ctrl.stats.stages_terminated >= 1 and ctrl.stage >= 1
    assert ("field", 1) in s.log  # stage b starts with the field again, after the return to T_init
    assert not any(o["terminate"] for o in outs[:10])


def test_closed_loop_checks_p_id_at_every_query():
    cfg = replace(SIDConfig(), stage_start_field=False)  # Alg. 2 as the paper has it: p_ID from the first decision
    s = _Script(field_norms=[1.0, 0.01], p_ids=[0.1, 0.9, 0.9], terms=[False, False, True])
    ctrl = SIDController(cfg, True, ["a"], s.canon, s.field, s.policy, s.p_id)
    ee = _pose(p=(0.3, 0.0, 0.4))
    outs = [ctrl.act(_obs(ee)) for _ in range(30)]
    assert [k for k, _ in s.log][:3] == ["field", "field", "policy"]
    assert ctrl.stats.routes["field"] == 1 and ctrl.stats.routes["policy"] >= 2
    assert outs[-1]["terminate"]  # the single stage terminated: the episode ends


def test_stage_start_field_slides_first_then_p_id_routes():
    ee = _pose(p=(0.3, 0.0, 0.4))
    for on, first in ((False, "policy"), (True, "field")):
        s = _Script(field_norms=[1.0, 0.01], p_ids=[0.9] * 20, terms=[False, True])
        ctrl = SIDController(replace(SIDConfig(), stage_start_field=on), True, ["a", "b"], s.canon, s.field, s.policy, s.p_id)
        for _ in range(40):
            ctrl.act(_obs(ee))
        kinds = [k for k, _ in s.log]
        assert kinds[0] == first  # p_ID 0.9 > ε_ID: Alg. 2 runs the policy; stage_start_field slides first
        if on:
            assert kinds[:3] == ["field", "field", "policy"] and ("field", 1) in s.log  # each stage slides first
            assert kinds.count("field") == 3  # ... then p_ID (0.9) keeps the policy: no re-entry mid-stage
        else:
            assert "field" not in kinds


def test_stage_start_field_is_closed_loop_only_and_keeps_checkpoints_and_open_hash():
    off = replace(SIDConfig(), stage_start_field=False)
    assert "stage_start_field" not in off.to_dict()  # records made before the option keep their hashes
    assert SIDConfig().to_dict()["stage_start_field"] is True  # the closed-loop default (experiments/eps_id/)
    assert SIDConfig().train_dict() == off.train_dict()  # routing only: one checkpoint for both
    assert SIDOpen().cfg.stage_start_field is False and SIDClosed().cfg.stage_start_field is True
    assert "stage_start_field" not in SIDOpen().config()


def test_flow_init_is_inference_only_and_checked():
    zero = replace(SIDConfig(), flow_init="zero")
    assert "flow_init" not in SIDConfig().to_dict()  # "noise" (the paper's) keeps the hashes of older records
    assert zero.to_dict()["flow_init"] == "zero" and zero.train_dict() == SIDConfig().train_dict()
    with pytest.raises(ValueError, match="flow_init"):
        replace(SIDConfig(), flow_init="mean")


def test_reroute_patience_keeps_the_policy_until_p_id_stays_low():
    """One low p_ID after a chunk re-routes with Alg. 2 (patience 1); with patience 2 it takes two in a
    row, and a high p_ID between them starts the count again."""
    ee = _pose(p=(0.3, 0.0, 0.4))

    def run(patience, p_ids):
        s = _Script(field_norms=[0.01] * 10, p_ids=list(p_ids), terms=[])
        cfg = replace(SIDConfig(), reroute_patience=patience, stage_start_field=False)
        ctrl = SIDController(cfg, True, ["a"], s.canon, s.field, s.policy, s.p_id)
        for _ in range(8 * 5):  # five chunks of n_exec = 8 steps
            ctrl.act(_obs(ee))
        return [k for k, _ in s.log], ctrl.stats

    kinds, stats = run(1, [0.9, 0.1])
    assert kinds[:2] == ["policy", "field"] and stats.patience_holds == 0  # Alg. 2
    kinds, stats = run(2, [0.9, 0.1, 0.9, 0.1, 0.1])
    assert kinds[:5] == ["policy"] * 4 + ["field"] and stats.patience_holds == 2
    assert "reroute_patience" not in SIDConfig().to_dict()  # 1 = Alg. 2: no method hash changes
    assert "reroute_patience" not in replace(SIDConfig(), reroute_patience=3).train_dict()  # routing only
    with pytest.raises(ValueError, match="reroute_patience"):
        SIDConfig(reroute_patience=0)


def _run_target_unseen(cfg: SIDConfig, steps: int, held: str | None = None) -> tuple[SIDController, list, np.ndarray, list[np.ndarray]]:
    """A closed-loop controller whose target is never seen (no pose, p_ID 0.1), driven for ``steps``
    steps with the EE following each commanded target (``held``: the wrist cloud's grasped key):
    (controller, the script's query log, T_init, the EE poses from T_init on)."""
    from tasks.geometry import action_to_ee_pose

    s = _Script(field_norms=[], p_ids=[0.1] * 100, terms=[])
    s.canon = lambda obs, key: Canonical(np.zeros((0, 3)), np.zeros((10, 3)), None, 0.0, False)  # target unseen
    ctrl = SIDController(cfg, True, ["a"], s.canon, s.field, s.policy, s.p_id)
    T_init = _pose(p=(0.5, 0.0, 0.44))
    ee, poses = T_init.copy(), [T_init.copy()]
    for _ in range(steps):
        obs = _obs(ee)
        obs["wrist_cloud"]["grasped"] = held
        ee = action_to_ee_pose(np.asarray(ctrl.act(obs)["action"], np.float64))
        poses.append(ee.copy())
    return ctrl, s.log, T_init, poses


def test_recoveries_visit_the_shifted_look_poses_in_turn():
    shifts = ((0.0, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, -0.1, 0.05))
    for cfg_shifts in (shifts, ()):
        ctrl, log, T_init, poses = _run_target_unseen(replace(SIDConfig(), recovery_shifts=cfg_shifts), 120)
        path = [T[:3, 3] for T in poses]
        assert ctrl.stats.recoveries == 3 and ("policy", 0) in log  # recoveries spent, still no pose: the policy
        # the EE reached each recovery's look pose, in turn (without shifts it never left T_init)
        first = [next((i for i, p in enumerate(path) if np.linalg.norm(p - T_init[:3, 3] - d) < 0.005), None)
                 for d in np.asarray(shifts)]
        if cfg_shifts:
            assert None not in first and first[1] < first[2]
        else:
            assert first[1] is None and first[2] is None


def test_recoveries_turn_about_the_tcp_as_configured():
    from tasks.geometry import rotation_angle, so3_exp

    turns = ((0.0, 0.0, 0.0), (0.26, 0.0, 0.0), (0.0, -0.26, 0.0))
    ctrl, _, T_init, poses = _run_target_unseen(replace(SIDConfig(), recovery_turns=turns, recovery_turns_when="always"), 150)
    assert ctrl.stats.recoveries == 3
    goals = [T_init[:3, :3] @ so3_exp(np.asarray(w)) for w in turns]
    # a look pose counts as reached within one step's turn (the return's arrival rule)
    tol = SIDConfig().look_turn + 1e-6
    first = [next((i for i, T in enumerate(poses) if rotation_angle(T[:3, :3].T @ R) <= tol
                   and np.linalg.norm(T[:3, 3] - T_init[:3, 3]) < 0.005), None) for R in goals]
    assert None not in first and first[1] < first[2]  # each turned look pose reached, in turn, in place
    # without turns the orientation never leaves T_init's
    _, _, T_init, poses = _run_target_unseen(replace(SIDConfig(), recovery_turns=(), recovery_turns_when="always"), 150)
    assert all(rotation_angle(T_init[:3, :3].T @ T[:3, :3]) < 1e-6 for T in poses)


def test_recovery_turns_when_holding_turn_only_the_recoveries_with_an_object_in_hand():
    from tasks.geometry import rotation_angle

    cfg = SIDConfig()  # the default (experiments/held_turn/): the first Recovery turns −30° about the TCP's y while holding
    assert cfg.recovery_turns == ((0.0, -0.52, 0.0),) and cfg.recovery_turns_when == "holding"
    assert "recovery_turns_when" in cfg.to_dict() and "recovery_turns_when" not in replace(cfg, recovery_turns_when="always").to_dict()
    unturned = replace(cfg, recovery_turns=(), recovery_turns_when="always")
    assert cfg.train_dict() == unturned.train_dict()  # inference only: the checkpoints stay
    from sid.method import SIDOpen
    assert SIDOpen().cfg.to_dict() == replace(unturned, term_from="first", stage_start_field=False).to_dict()  # sid-open unchanged
    turned = {}
    for held in (None, "teapot"):
        ctrl, _, T_init, poses = _run_target_unseen(cfg, 150, held)
        assert ctrl.stats.recoveries == 3
        turned[held] = max(rotation_angle(T_init[:3, :3].T @ T[:3, :3]) for T in poses)
    assert turned[None] < 1e-6  # nothing held: every Recovery goes to T_init unturned
    assert abs(turned["teapot"] - 0.52) <= SIDConfig().look_turn  # holding: the first Recovery turns by 30° (within one step)
    with pytest.raises(ValueError, match="recovery_turns_when"):
        replace(SIDConfig(), recovery_turns_when="sometimes")


def test_termination_is_decided_on_the_observed_state():
    """term_from="first": an end planned 2 steps ahead cuts the executed chunk there and the next
    query's first step decides (so a state that does not look finished goes on); term_from="chunk"
    ends at the planned step itself."""
    ee = _pose(p=(0.3, 0.0, 0.4))
    for mode, confirmed in (("first", True), ("first", False), ("chunk", False)):
        s = _Script(field_norms=[0.01], p_ids=[], terms=[True])
        ctrl = SIDController(replace(SIDConfig(), term_from=mode), False, ["a"], s.canon, s.field, s.policy, s.p_id)
        ctrl.act(_obs(ee))  # the field converges at once; the first chunk plans the end at its step 2
        s.ended = confirmed  # what the query at that step will see
        outs = [ctrl.act(_obs(ee)) for _ in range(3)]
        ends = mode == "chunk" or confirmed
        assert [o["terminate"] for o in outs][:2] == [False, ends], (mode, confirmed)
        assert [k for k, _ in s.log].count("policy") == (1 if mode == "chunk" else 2)


def test_ensembled_termination_ends_the_one_step_from_the_end_loop():
    """Each query says "not yet" at its first step (0.4) and "ended" from its second on (0.8):
    term_from="first" executes one step and asks again, forever; "ensemble" averages the first step
    with the previous chunk's prediction for it (0.6 > ε_term) and ends at the second query."""
    ee = _pose(p=(0.3, 0.0, 0.4))
    for mode, ends in (("first", False), ("ensemble", True)):
        s = _Script(field_norms=[0.01], p_ids=[], terms=[])

        def policy(c, width, stage, progress, s=s):
            chunk = s.policy(c, width, stage, progress)
            chunk[0, 10], chunk[1:, 10] = 0.4, 0.8
            return chunk

        ctrl = SIDController(replace(SIDConfig(), term_from=mode), False, ["a"], s.canon, s.field, policy, s.p_id)
        outs = [ctrl.act(_obs(ee)) for _ in range(6)]
        assert any(o["terminate"] for o in outs) == ends, mode
        if ends:
            assert [o["terminate"] for o in outs][:2] == [False, True]


def test_patient_termination_ends_the_loop_only():
    """term_from="patience": the one-step-from-the-end loop ends at the term_patience-th query in a
    row; a chunk that runs to its planned end and is then confirmed ends as with "first"."""
    ee = _pose(p=(0.3, 0.0, 0.4))
    cfg = replace(SIDConfig(), term_from="patience", term_patience=3)
    s = _Script(field_norms=[0.01], p_ids=[], terms=[])

    def looping(c, width, stage, progress, s=s):
        chunk = s.policy(c, width, stage, progress)
        chunk[0, 10], chunk[1:, 10] = 0.4, 0.8
        return chunk

    ctrl = SIDController(cfg, False, ["a"], s.canon, s.field, looping, s.p_id)
    outs = [ctrl.act(_obs(ee)) for _ in range(6)]
    assert [o["terminate"] for o in outs][:3] == [False, False, True]  # queries 1, 2, 3: the 3rd ends
    assert [k for k, _ in s.log].count("policy") == 3
    for confirmed in (True, False):  # an end planned at step 2, then "first"'s decision on the next query
        s = _Script(field_norms=[0.01], p_ids=[], terms=[True])
        ctrl = SIDController(cfg, False, ["a"], s.canon, s.field, s.policy, s.p_id)
        ctrl.act(_obs(ee))
        s.ended = confirmed
        outs = [ctrl.act(_obs(ee)) for _ in range(3)]
        assert [o["terminate"] for o in outs][:2] == [False, confirmed], confirmed
    with pytest.raises(ValueError, match="term_from"):
        SIDConfig(term_from="last")


def test_ensemble_but_last_ensembles_every_stage_but_the_tasks_last():
    """term_from="ensemble-but-last": in the one-step-from-the-end loop the first of two stages ends at
    its 2nd query (ensemble), the last at its term_patience-th (patience)."""
    ee = _pose(p=(0.3, 0.0, 0.4))
    s = _Script(field_norms=[0.01, 0.01], p_ids=[], terms=[])

    def looping(c, width, stage, progress, s=s):
        chunk = s.policy(c, width, stage, progress)
        chunk[0, 10], chunk[1:, 10] = 0.4, 0.8
        return chunk

    cfg = replace(SIDConfig(), term_from="ensemble-but-last", term_patience=4)
    ctrl = SIDController(cfg, False, ["a", "b"], s.canon, s.field, looping, s.p_id)
    outs = [ctrl.act(_obs(ee)) for _ in range(40)]
    queries = [stage for kind, stage in s.log if kind == "policy"]
    assert queries.count(0) == 2 and queries.count(1) == 4  # stage "a" by ensemble, "b" by patience
    assert [o["terminate"] for o in outs].count(True) >= 1 and ctrl.mode == "done"


def test_patient_termination_keeps_the_policy_on_while_the_loop_lasts():
    """Closed loop, term_from="patience": while each query plans the end one step ahead, p_ID is not
    consulted and the field does not run (it would slide back from the stage's end); "first" hands
    the same falling p_ID to the field."""
    ee = _pose(p=(0.3, 0.0, 0.4))

    def run(term_from):
        s = _Script(field_norms=[0.01] * 10, p_ids=[0.9] + [0.1] * 20, terms=[])

        def looping(c, width, stage, progress, s=s):
            chunk = s.policy(c, width, stage, progress)
            chunk[0, 10], chunk[1:, 10] = 0.4, 0.8
            return chunk

        cfg = replace(SIDConfig(), term_from=term_from, term_patience=4, stage_start_field=False)  # p_ID from step 0
        ctrl = SIDController(cfg, True, ["a"], s.canon, s.field, looping, s.p_id)
        outs = [ctrl.act(_obs(ee)) for _ in range(6)]
        return [k for k, _ in s.log], [o["terminate"] for o in outs], ctrl.stats

    kinds, ends, stats = run("patience")
    assert kinds == ["policy"] * 4 and ends[:4] == [False, False, False, True]
    assert stats.loop_holds == 3 and stats.field_calls == 0
    kinds, ends, stats = run("first")
    assert "field" in kinds and not any(ends) and stats.loop_holds == 0


def test_progress_input_follows_the_policys_own_close_and_resets_per_stage():
    """The policy gets zeros until it closes the gripper after an open command of its own in this
    stage, then T_close⁻¹·T_now of the measured EE poses; the next stage starts at zero again (a
    grasp carried over, or fingers closed from the stage's first command, is no close)."""
    s = _Script(field_norms=[0.01, 0.01], p_ids=[], terms=[])
    queries = []

    def policy(c, width, stage, progress):
        queries.append((stage, progress.copy()))
        chunk = s.policy(c, width, stage, progress)
        chunk[:, 9] = -1.0  # closed (stage 1: from its first command on, which is no close) ...
        if len(queries) == 1:
            chunk[0, 9] = 1.0  # ... after one open command in stage 0: a close at the chunk's second step
        chunk[:, 10] = 1.0 if len(queries) == 3 else 0.0  # stage 0 ends at its third query
        return chunk

    # term_from "first": the stage ends at the very query that says so ("ensemble" would wait one step more)
    cfg = replace(SIDConfig(), n_exec=2, term_from="first")
    ctrl = SIDController(cfg, False, ["a", "b"], s.canon, s.field, policy, s.p_id)
    ee0 = _pose(p=(0.3, 0.0, 0.4))
    ctrl.act(_obs(ee0))  # slide (converged) → first query, its open command
    assert ctrl.T_close is None
    ctrl.act(_obs(ee0))  # its close, at ee0
    ee1 = ee0 @ _pose(p=(0.0, 0.0, -0.03))
    ctrl.act(_obs(ee1))  # second query, 3 cm after the close along the hand's −z
    ctrl.act(_obs(ee1))
    ee2 = ee1 @ _pose(p=(0.0, 0.0, -0.02))
    ctrl.act(_obs(ee2))  # third query: ends stage 0
    assert [q[0] for q in queries] == [0, 0, 0]
    assert (queries[0][1] == 0).all()
    assert np.allclose(queries[1][1], grasp_odometry(ee0, ee1, 1)) and np.isclose(queries[1][1][3], -0.3)
    assert np.allclose(queries[2][1], grasp_odometry(ee0, ee2, 3))  # closed at step 1, queried at step 4
    assert ctrl.stage == 1 and ctrl.T_close is None
    for _ in range(300):  # back to the look pose, slide, then stage 1's queries
        ctrl.act(_obs(ee0))
        if len(queries) > 4:
            break
    assert [q[0] for q in queries[3:5]] == [1, 1] and all((q[1] == 0).all() for q in queries[3:5])
    assert ctrl.T_close is None


def test_segment_erosion_and_fragments():
    # a flat disc facing the camera at 30 cm, one point per pixel (as a rendered segment), 25 px radius
    u, v = np.meshgrid(np.arange(384) + 0.5, np.arange(384) + 0.5)
    r_px = np.hypot(u - 192, v - 192).ravel()
    inside = r_px < 25
    P = np.column_stack([(u.ravel() - 192) / 192 * 0.3, (v.ravel() - 192) / 192 * 0.3, np.full(u.size, 0.3)])[inside]
    keep = erode_segment(P, K, 384, 2)
    r = r_px[inside]
    assert keep[r < 22].all() and not keep[r > 24].any()  # the rim goes, the inside stays
    assert erode_segment(P, K, 384, 0).all()
    corr = SegmentCorruptor(replace(CorruptionModel(), p_fragment=1.0, p_confuse=0.0), np.random.default_rng(0))
    out, which = corr(P, np.zeros((0, 3)), {}, K, 384)
    assert which is None and len(out) < len(P)


def test_stray_points_come_from_the_targets_neighbourhood():
    # a 20 cm bar at 30 cm; one neighbour 2 cm past its end, another 8 cm beside its middle (inside the
    # sphere about the bar's centroid that the old rule drew from, 8 cm from every bar point)
    bar = np.column_stack([np.linspace(-0.1, 0.1, 400), np.zeros(400), np.full(400, 0.3)])
    touching = np.array([0.12, 0.0, 0.3]) + np.random.default_rng(1).normal(0, 0.002, (50, 3))
    beside = np.array([0.0, 0.08, 0.3]) + np.random.default_rng(2).normal(0, 0.002, (50, 3))
    model = replace(CorruptionModel(), erosion_px=(0, 0), p_fragment=0.0, p_confuse=0.0, stray_frac=(0.05, 0.05))
    out, _ = SegmentCorruptor(model, np.random.default_rng(0))(bar, np.concatenate([touching, beside]), {}, K, 384)
    added = out[len(bar):]
    assert len(added) == 20 and (np.abs(added - [0.12, 0.0, 0.3]).max(1) < 0.01).all()
    out, _ = SegmentCorruptor(model, np.random.default_rng(0))(bar, beside, {}, K, 384)
    assert len(out) == len(bar)  # nothing within 3 cm: nothing bleeds in
    assert len(points_near(touching, bar, 0.03)) == 50 and len(points_near(beside, bar, 0.03)) == 0


def test_segment_pixels_recover_the_pixels_of_mm_truncated_points():
    # a tilted plane 30–40 cm away, one point per pixel centre, stored as the CPU renderer does:
    # int16 mm truncated toward zero (tasks.perception.capture); projecting them as they are
    # put a third of such points on a neighbour's pixel
    u, v = np.meshgrid(np.arange(100, 300), np.arange(120, 260))
    z = 0.3 + 0.1 * (u - 100) / 200
    ray = np.stack([(u + 0.5 - 192) / 192, (v + 0.5 - 192) / 192, np.ones_like(z, float)], -1)
    P = (ray * z[..., None]).reshape(-1, 3)
    Q = np.trunc(P * 1000) / 1000  # toward zero, as the int16 picture
    pu, pv = segment_pixels(Q, K, 384)
    assert len(np.unique(pv * 384 + pu)) == len(Q)  # every pixel recovered once
    off = (pu != u.ravel()) | (pv != v.ravel())
    # only points within 1 mm of an axis (they read 0 from either side) may trade pixels, with each other
    assert np.isin(u.ravel()[off & (pu != u.ravel())], [191, 192]).all() and np.isin(v.ravel()[off & (pv != v.ravel())], [191, 192]).all()
    inside = (u.ravel() >= 102) & (u.ravel() <= 297) & (v.ravel() >= 122) & (v.ravel() <= 257)
    assert np.array_equal(erode_segment(Q, K, 384, 2), inside)  # a 2 px rim goes, nothing else
    fu, fv = segment_pixels(P, K, 384)  # float positions (the GPU path): as they are
    assert np.array_equal(fu, u.ravel()) and np.array_equal(fv, v.ravel())


def test_points_sharing_a_pixel_go_to_the_nearest_free_neighbours_in_order():
    # four points projecting into pixel (200, 200), off-grid floats so they stay where they fall: the
    # first keeps it, each later one takes the free 8-neighbour nearest its projection
    fu = np.array([200.5, 200.9, 200.9, 200.1])
    fv = np.array([200.5, 200.5, 200.9, 200.5])
    z = 0.3 + 1e-7 * np.arange(4)
    P = np.column_stack([(fu - 192) / 192 * z, (fv - 192) / 192 * z, z])
    u, v = segment_pixels(P, K, 384)
    assert list(zip(u.tolist(), v.tolist(), strict=True)) == [(200, 200), (201, 200), (200, 201), (199, 200)]
    u, v = segment_pixels(np.repeat(P[:1], 10, 0), K, 384)  # ten on one pixel: nine neighbours, one left over
    assert len(set(zip(u.tolist(), v.tolist(), strict=True))) == 9


def test_confusion_switches_to_the_lookalike_and_back():
    corr = SegmentCorruptor(replace(CorruptionModel(), p_confuse=1.0, erosion_px=(0, 0), p_fragment=0.0,
                                    stray_frac=(0, 0)), np.random.default_rng(0))
    target, look = np.zeros((50, 3)) + [0, 0, 0.3], np.zeros((40, 3)) + [0.1, 0, 0.3]
    out, which = corr(target, np.zeros((0, 3)), {3: look}, K, 384)
    assert which == 3 and np.array_equal(out, look) and corr.events["confusions"] == 1
    out, which = corr(target, np.zeros((0, 3)), {}, K, 384)  # the look-alike left the view: back on target
    assert which is None and np.array_equal(out, target)


def test_confusion_only_with_a_lookalike_of_the_queried_object():
    """pnp_box's look-alike is a cube of the pick object's size: the tracker may drift onto it while it
    tracks the object, never while it tracks the box (experiments/lookalike_fix/)."""
    pts = np.concatenate([np.zeros((60, 3)) + [0, 0, 0.3], np.zeros((60, 3)) + [0.1, 0, 0.3]])
    T = _pose(p=(0, 0, 0.3))
    wc = {"labels": ["box", "object", "gripper"], "points": pts.astype(np.float32), "label": np.repeat([0, 1], 60),
          "grasped": None, "distractor_points": np.zeros((40, 3), np.float32) + [0, 0.1, 0.3],
          "distractor_label": np.zeros(40, int), "distractor_lookalike": np.array([True, False])}
    obs = {"wrist_cloud": wc, "object_poses": {"K": K, "objects": {"box": T, "object": T},
                                               "distractors": [_pose(p=(0, 0.1, 0.3)), T]}}
    model = replace(CorruptionModel(), p_confuse=1.0, erosion_px=(0, 0), p_fragment=0.0, stray_frac=(0, 0))
    canon = Canonicaliser({}, True, np.random.default_rng(0), corruption=model, lookalike_of=["object", None])
    assert not any(canon(obs, "box").confused for _ in range(20))
    assert canon(obs, "object").confused
    blind = Canonicaliser({}, True, np.random.default_rng(0), corruption=model)  # no look-alikes known: none
    assert not blind(obs, "object").confused


@pytest.mark.parametrize("task,key", [("pnp_box", "object"), ("multi_pnp_box", "object_0"), ("hang_cup", "mug"),
                                      ("hang_tape", "tape"), ("pour_water", "cup"), ("open_drawer", "drawer_handle")])
def test_each_tasks_lookalike_imitates_its_target(task, key):
    from bench.episode import make_env

    env = make_env(task, "clutter", "workspace")
    env.reset(seed=3)
    u, of = env.unwrapped, lookalike_targets(env)
    env.close()
    assert len(of) == len(u.active_distractors) and of[0] == key  # a look-alike always comes first
    assert all(k is None for k, i in zip(of, u.active_distractors, strict=True) if i >= len(u.clutter_lookalikes()))
    assert lookalike_targets(None) == []


def test_noisy_oracle_latency_noise_and_dropout():
    est = NoisyOraclePose(NoisyOracleModel(), np.random.default_rng(0))
    T0, T1 = _pose(p=(0, 0, 0.3)), _pose(p=(0.05, 0, 0.3))
    x0, s0 = est("k", T0, 1000, 1000, 0.3)
    x1, _ = est("k", T1, 1000, 1000, 0.3)
    assert np.linalg.norm(x0[:3, 3] - T0[:3, 3]) < 0.015 and s0 == pytest.approx(1.0)
    assert np.linalg.norm(x1[:3, 3] - T0[:3, 3]) < 0.015  # one step late: still the previous pose
    errs = [np.linalg.norm(est("k", T0, 1000, 1000, 0.3)[0][:3, 3] - T0[:3, 3]) for _ in range(300)]
    assert 0.003 < np.mean(errs) < 0.008  # ≈ σ_t·√(8/π) = 4.8 mm at full visibility and 30 cm
    x, s = est("k", T0, 200, 1000, 0.3)
    assert x is None and s == pytest.approx(0.2)  # below 30 % visible: no pose


def test_noisy_oracle_visibility_is_the_current_segments():
    """The visible fraction pairs the current count with the current depth, not the lagged pose's:
    a key last queried close (z 0.15) and queried again from 0.45 m with 90 % of its reference
    pixels there keeps its pose (the lagged one), and 20 % there still drops out."""
    close, far = _pose(p=(0, 0, 0.15)), _pose(p=(0, 0, 0.45))
    for n, visible in ((900, True), (200, False)):
        est = NoisyOraclePose(NoisyOracleModel(), np.random.default_rng(0))
        est("k", close, 4000, 1000, 0.45)
        x, s = est("k", far, n, 1000, 0.45)
        assert s == pytest.approx(n / 1000)
        assert (x is not None) == visible
        if visible:
            assert np.linalg.norm(x[:3, 3] - close[:3, 3]) < 0.02  # one query late: the close pose


def test_policy_net_shapes_and_id_head_stop_gradient():
    torch.manual_seed(0)
    net = SIDPolicyNet(2, 4, 11, (16, 32), 8, 64, 2)
    pts, mask = torch.randn(3, 20, 4), torch.ones(3, 20, dtype=torch.bool)
    mask[0] = False  # a sample with nothing visible still gets a finite feature
    cond = net.condition(pts, mask, torch.full((3,), 0.05), torch.tensor([0, 1, 1]))
    assert torch.isfinite(cond).all()
    net.id_logit(cond).sum().backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in net.encoder.parameters())
    g = torch.Generator().manual_seed(0)
    a = net.sample(cond.detach(), 3, generator=g)
    assert a.shape == (3, 4, 11)
    b = net.sample(cond.detach(), 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a, b)
    # init "zero" starts the integration at A⁰ = 0: the same chunk whatever the generator, and not a's
    z1 = net.sample(cond.detach(), 3, generator=torch.Generator().manual_seed(0), init="zero")
    z2 = net.sample(cond.detach(), 3, generator=torch.Generator().manual_seed(1), init="zero")
    assert torch.equal(z1, z2) and not torch.allclose(z1, a)
    # the clip range bounds the sampled chunk (x-prediction: the last Euler step lands on D_θ)
    with torch.no_grad():
        net.velocity[-1].weight.zero_()  # a denoiser that asks for huge actions, whatever its input
        net.velocity[-1].bias.fill_(50.0)  # (weights of 50 made the sign depend on the random init)
    lo, hi = -torch.ones(11), torch.linspace(0.5, 2.0, 11)
    c = net.sample(cond.detach(), 3, generator=torch.Generator().manual_seed(0), clip=(lo, hi))
    assert (c >= lo - 1e-5).all() and (c <= hi + 1e-5).all()
    assert torch.allclose(c, hi.expand_as(c), atol=1e-4)


def test_smoke_training_and_checkpoint_round_trip(tmp_path, monkeypatch):
    """Train on a 1-demo set of open_drawer in seconds, reload, refuse a mismatched config."""
    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path / "cache"))
    from bench.contract import checkpoint_dir, get_profile
    from bench.demos import record_demo_set
    from sid import method as sm

    demos = record_demo_set("open_drawer", 1, "id", 0)
    m = sm.SIDClosed()
    m.cfg = replace(m.cfg, omega_ood_views=2, field_train_steps=400, train_steps=300, field_samples=5000)
    prof = replace(get_profile("smoke"), train_scale=0.2)
    out = sm.train_sid(demos, "open_drawer", m.cfg, prof, log=None)
    flow = [c[1] for c in out["curves"]["policy"]]
    assert flow[-1] < flow[0] * 0.8  # the flow-matching loss goes down
    field = [c[1] for c in out["curves"]["field"]]
    assert field[-1] < field[0] * 0.5
    path = checkpoint_dir(m, "open_drawer", demos.id, prof)
    sm._save(path, out["meta"], out["field"], out["policy"], out["curves"])
    model = sm.load_model(path, m.cfg, demos.id)
    x = np.array(out["meta"]["X_demo"][0][0])
    p, r6 = sm.field_input(x[None], model.omega, np.array([0]), m.cfg.sigma_p)
    with torch.no_grad():
        assert torch.equal(model.field(p, r6, torch.tensor([0])), out["field"](p, r6, torch.tensor([0])))
    with pytest.raises(sm.CheckpointMismatch):
        sm.load_model(path, replace(m.cfg, sigma_p=0.1), demos.id)
    with pytest.raises(sm.CheckpointMismatch):
        sm.load_model(path, m.cfg, "another-demo-set")
    # a checkpoint whose meta matches but whose weights do not fit the networks (older code): refused
    other = replace(m.cfg, progress_input="none")
    meta = json.loads((path / "meta.json").read_text())
    (path / "meta.json").write_text(json.dumps({**meta, "train_config": other.train_dict()}))
    with pytest.raises(sm.CheckpointMismatch, match="does not fit"):
        sm.load_model(path, other, demos.id)


def test_train_seed_gives_an_independent_but_reproducible_training(tmp_path, monkeypatch):
    """Same train_seed twice: equal weights; another train_seed: other weights, another checkpoint."""
    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path / "cache"))
    from bench.contract import checkpoint_dir, get_profile, method_hash
    from bench.demos import record_demo_set
    from sid import method as sm

    demos = record_demo_set("open_drawer", 1, "id", 0)
    cfg = replace(sm.SIDClosed().cfg, omega_ood_views=2, field_train_steps=20, train_steps=20, field_samples=2000)
    prof = get_profile("smoke")

    def weights(c):
        out = sm.train_sid(demos, "open_drawer", c, prof, log=None)
        return torch.cat([p.detach().flatten() for p in [*out["field"].parameters(), *out["policy"].parameters()]])

    a, b, other = weights(cfg), weights(cfg), weights(replace(cfg, train_seed=1))
    assert torch.equal(a, b)
    assert not torch.allclose(a, other)
    m0, m1 = sm.SIDClosed(), sm.SIDClosed()
    m1.cfg = replace(m1.cfg, train_seed=1)
    assert method_hash(m0) != method_hash(m1)
    assert checkpoint_dir(m0, "open_drawer", demos.id, prof) != checkpoint_dir(m1, "open_drawer", demos.id, prof)


def test_gripper_command_threshold_and_hysteresis():
    from sid.pipeline import gripper_command

    assert [gripper_command(v, -1.0, 0.0) for v in (0.3, 0.0, -0.3)] == [1.0, -1.0, -1.0]
    # with a band, values inside it hold the current command either way; outside it they switch
    assert [gripper_command(v, -1.0, 0.5) for v in (0.4, -0.4, 0.6)] == [-1.0, -1.0, 1.0]
    assert [gripper_command(v, 1.0, 0.5) for v in (-0.4, 0.4, -0.6)] == [1.0, 1.0, -1.0]


def test_gripper_command_snaps_to_the_demos_levels():
    """A partial opening the demos used (hang_cup's release −0.2) is executed as such, not rounded
    to "closed" by the binary threshold."""
    from sid.pipeline import gripper_command

    levels = (-1.0, -0.2, 1.0)
    assert [gripper_command(v, -1.0, 0.0, levels) for v in (-0.9, -0.3, -0.1, 0.3, 0.5)] == [-1.0, -0.2, -0.2, -0.2, 1.0]
    assert gripper_command(-0.2, -1.0, 0.0) == -1.0  # the binary levels: the same sample stays closed
    # hysteresis between adjacent levels: around the midpoint (−0.6) the current level holds
    assert [gripper_command(v, -1.0, 0.1, levels) for v in (-0.55, -0.45)] == [-1.0, -0.2]


def test_gripper_levels_of_a_demo_file_and_the_controller_executes_them(tmp_path):
    import h5py

    from sid.data import gripper_levels

    with h5py.File(tmp_path / "t.h5", "w") as f:
        f["traj_0/sid_bench/gripper_cmd"] = np.array([1.0, 1.0, -1.0, -1.0, -0.2], np.float32)
        f["traj_1/sid_bench/gripper_cmd"] = np.array([1.0, -1.0, 0.4], np.float32)
    levels = gripper_levels(tmp_path / "t.h5")
    assert levels == (-1.0, -0.2, 0.4, 1.0)

    s = _Script(field_norms=[0.01], p_ids=[], terms=[])

    def releasing(c, width, stage, progress):
        chunk = s.policy(c, width, stage, progress)
        chunk[:, 9] = -0.25  # the policy samples near the demos' partial release
        return chunk

    for lv, expect in ((levels, -0.2), ((-1.0, 1.0), -1.0)):
        ctrl = SIDController(SIDConfig(), False, ["a"], s.canon, s.field, releasing, s.p_id, lv)
        outs = [ctrl.act(_obs(_pose(p=(0.3, 0.0, 0.4)))) for _ in range(4)]
        assert outs[-1]["action"][-1] == pytest.approx(expect)


def test_id_floor_perturbs_the_id_heads_positives_after_contact_only():
    """SIDConfig.id_floor: past the reach end the head's positives sit at ≥ f of their trajectory's ξ
    (the target seen from that perturbed EE); the policy's samples stay the demo's; 0 draws nothing."""
    frames, ee, T_ee_c, obj_w = _synthetic_frames()
    cfg = replace(SIDConfig(), horizon=4, n_target_points=8, n_hand_points=4, id_floor=0.5)
    aug = Augmenter(frames, cfg, K, 384, 0.01, 4.0, np.random.default_rng(4))
    b = aug.id_batch(64)
    xi = aug.xi[frames.seg[b["rows"]]]  # (B, n_traj, 6); which trajectory each sample drew is not returned
    late = b["rows"] > frames.segments[0].reach_end
    assert late.any() and (~late).any()
    for i, t in enumerate(b["rows"]):
        T_id = b["T_id"][i]
        m = perturbation_magnitude(T_id, cfg.id_max_trans, cfg.id_max_rot)
        if late[i]:
            assert np.allclose(b["T_aug"][i, 0], np.eye(4), atol=1e-12)  # the policy's sample: the demo
            assert any(np.allclose(T_id, ee_perturbation(0.5 * x), atol=1e-9) for x in xi[i])  # f·ξ of its trajectory
        else:
            assert m >= perturbation_magnitude(b["T_aug"][i, 0], cfg.id_max_trans, cfg.id_max_rot) - 1e-9
        seen = transform_points(inv(ee[t] @ T_id @ T_ee_c), obj_w[None])[0]
        valid = b["id_mask"][i, :8]
        assert np.allclose(b["id_points"][i, :8][valid, :3], seen, atol=1e-5)
    moved = [perturbation_magnitude(b["T_id"][i], cfg.id_max_trans, cfg.id_max_rot) for i in np.flatnonzero(late)]
    assert max(moved) > 0.1
    assert "id_points" not in Augmenter(frames, replace(cfg, id_floor=0.0), K, 384, 0.01, 4.0, np.random.default_rng(4)).id_batch(8)
    assert "id_floor" not in SIDConfig().to_dict() and cfg.train_dict()["id_floor"] == 0.5
    with pytest.raises(ValueError, match="id_floor"):
        replace(SIDConfig(), id_floor=1.5)
