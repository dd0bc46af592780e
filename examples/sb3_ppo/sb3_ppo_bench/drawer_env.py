"""The learning problem PPO solves on open_drawer: a featuriser of privileged sim state, a small
delta action space turned into the absolute ``pd_ee_pose`` target, and a shaped, privileged reward.

Everything here reads the simulator directly (the TCP pose, the handle's pose, the drawer joint):
the agent is *privileged*, a reference row like the scripted expert, never a perception method.

The agent commands

- a TCP position delta (≤ ``max_delta`` m per control step along each axis of the handle's
  frame), accumulated into a commanded target that may lead the measured TCP by ≤ ``max_lead`` m
  and stays inside a box around the handle (``box``);
- the gripper (≥ 0: pre-open, < 0: closed).

The TCP orientation is not learned: the command turns (≤ ``rot_speed`` a step) toward the
top-down, handle-aligned grasp orientation computed from the handle's pose, as the scripted expert's
grasp is (``tasks.envs.open_drawer.grasp_rotation``, rebuilt here from public helpers).

Both the training env (:class:`DrawerDeltaEnv`) and the evaluated policy use the same
:class:`DeltaController` and :func:`features`, so what the policy sees and does at evaluation is
exactly what it was trained on.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation

from tasks.envs.open_drawer import GRIP_PREOPEN, TILT
from tasks.expert import GRIPPER_CLOSED
from tasks.geometry import ee_pose_action, inv, look_down, nearest_heading, so3_exp, yaw_of

HANDLE = "drawer_handle"
N_FEATURES = 16
N_ACTIONS = 4


@dataclass(frozen=True)
class ControlConfig:
    max_delta: float = 0.015  # m per control step, per axis of the handle frame (the expert approaches at 0.015)
    max_lead: float = 0.04  # m: the commanded target never leads the measured TCP by more
    rot_speed_deg: float = 6.0  # the command's turn toward the grasp orientation, per step
    box_lo: tuple = (-0.20, -0.20, -0.04)  # commanded TCP − handle, handle frame (m): where the target may go
    box_hi: tuple = (0.12, 0.20, 0.36)
    grip_open: float = GRIP_PREOPEN
    grip_closed: float = GRIPPER_CLOSED

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class RewardConfig:
    """Per step, ``scale · (dense − dense_max)`` ≤ 0, plus ``scale · success_bonus`` at the success
    step (which ends the episode). The dense part is 1 − tanh(reach_scale · |TCP − grasp point|)
    (``w_reach``), holding the handle (``w_grasp``) and the opening / (the task's open fraction ×
    travel), clipped to 1 (``w_open``). Shifted to ≤ 0 so that ending the episode by succeeding is
    always worth more than lingering just short of the goal (a positive dense reward taught the
    first trial runs to hold the drawer at 55 % open for the rest of the episode)."""

    reach_scale: float = 10.0
    w_reach: float = 1.0
    w_grasp: float = 1.0
    w_open: float = 3.0
    success_bonus: float = 5.0
    scale: float = 0.1

    @property
    def dense_max(self) -> float:
        return self.w_reach + self.w_grasp + self.w_open

    def to_dict(self) -> dict:
        return asdict(self)


def grasp_rotation(T_handle: np.ndarray, look_pose: np.ndarray) -> np.ndarray:
    """The expert's grasp orientation (tasks.envs.open_drawer.grasp_rotation) from the handle's pose."""
    Rc = T_handle[:3, :3]
    ref = yaw_of(look_pose[:3, :3]) + np.pi / 4
    R0 = look_down(nearest_heading(yaw_of(Rc) + np.pi / 2, np.pi, ref))
    return so3_exp(-TILT * Rc[:, 1]) @ R0


def _angle(R0: np.ndarray, R1: np.ndarray) -> float:
    """The angle of the rotation R0ᵀ R1."""
    c = (np.trace(R0.T @ R1) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _rotate_toward(R0: np.ndarray, R1: np.ndarray, max_angle: float) -> np.ndarray:
    """R0 turned toward R1 about their relative axis by at most ``max_angle``."""
    ang = _angle(R0, R1)
    if ang <= max_angle:
        return R1.copy()
    w = Rotation.from_matrix(R0.T @ R1).as_rotvec()
    return R0 @ so3_exp(w * (max_angle / ang))


class Snapshot:
    """The privileged state the agent reads at one control step (read once, used by the features,
    the reward and the next command): world poses of the handle and the TCP, the grasp orientation
    and point, the drawer's opening, the gripper's width, whether the handle is held."""

    def __init__(self, u):
        self.T_h = u.object_pose(HANDLE)
        self.R_h, self.p_h = self.T_h[:3, :3], self.T_h[:3, 3]
        self.tcp = u.tcp_pose()
        self.T_base_inv = inv(u.base_pose())
        self.R_goal = grasp_rotation(self.T_h, u.look_pose())
        # where the TCP grasps the bar (the expert's handle_target): the bar centre, 4 mm along the approach
        self.grasp_point = self.p_h + 0.004 * self.R_goal[:, 2]
        self.vel = u.agent.tcp.linear_velocity[0].cpu().numpy().astype(np.float64)
        qpos = u.agent.robot.get_qpos()[0].cpu().numpy()
        self.width = float(qpos[-2:].sum())
        spec = u.cabinet_spec
        self.opening = float(u.drawer_opening()[0]) / spec.travel  # fraction of the travel
        self.open_fraction = spec.open_fraction
        self.grasped = bool(u.is_grasped(HANDLE))


class DeltaController:
    """The commanded TCP target (world) and its update from a normalised action in [−1, 1]^4."""

    def __init__(self, cfg: ControlConfig):
        self.cfg = cfg
        self.cmd: np.ndarray | None = None
        self.gripper = cfg.grip_open

    def reset(self, s: Snapshot) -> None:
        self.cmd = s.tcp.copy()
        self.gripper = self.cfg.grip_open

    def step(self, s: Snapshot, action: np.ndarray) -> np.ndarray:
        """Advance the command by ``action`` and return the absolute ``pd_ee_pose`` action."""
        c = self.cfg
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        p = self.cmd[:3, 3] + s.R_h @ (a[:3] * c.max_delta)
        rel = np.clip(s.R_h.T @ (p - s.p_h), c.box_lo, c.box_hi)  # stay in the box around the handle
        p = s.p_h + s.R_h @ rel
        lead = p - s.tcp[:3, 3]
        n = np.linalg.norm(lead)
        if n > c.max_lead:
            p = s.tcp[:3, 3] + lead * (c.max_lead / n)
        self.cmd[:3, 3] = p
        self.cmd[:3, :3] = _rotate_toward(self.cmd[:3, :3], s.R_goal, np.deg2rad(c.rot_speed_deg))
        self.gripper = c.grip_open if a[3] >= 0 else c.grip_closed
        return ee_pose_action(s.T_base_inv @ self.cmd, self.gripper)


def features(s: Snapshot, ctrl: DeltaController) -> np.ndarray:
    """The agent's observation (N_FEATURES,), from privileged state, roughly in [−1, 1]:
    TCP − grasp point and command − TCP in the handle frame, the TCP's velocity, the orientation
    still to turn, the gripper's width and command, whether it holds the handle, the drawer's opening."""
    Rt = s.R_h.T
    rel = Rt @ (s.tcp[:3, 3] - s.grasp_point)
    lead = Rt @ (ctrl.cmd[:3, 3] - s.tcp[:3, 3])
    f = np.concatenate([
        rel / 0.2, lead / ctrl.cfg.max_lead, (Rt @ s.vel) / 0.3,
        [_angle(s.tcp[:3, :3], s.R_goal) / np.pi, s.width / 0.08, 1.0 if ctrl.gripper > 0 else -1.0,
         1.0 if s.grasped else 0.0, s.opening, s.opening / s.open_fraction, np.linalg.norm(rel) / 0.2],
    ])
    assert f.shape == (N_FEATURES,)
    return np.clip(f, -5.0, 5.0).astype(np.float32)


def shaped_reward(s: Snapshot, rcfg: RewardConfig, success: bool) -> float:
    """The shaped reward (:class:`RewardConfig`) from privileged state; the task itself has none."""
    d = np.linalg.norm(s.tcp[:3, 3] - s.grasp_point)
    frac = min(max(s.opening / s.open_fraction, 0.0), 1.0)
    r = rcfg.w_reach * (1.0 - np.tanh(rcfg.reach_scale * d)) + rcfg.w_grasp * float(s.grasped) \
        + rcfg.w_open * frac - rcfg.dense_max + (rcfg.success_bonus if success else 0.0)
    return float(r * rcfg.scale)


class DrawerDeltaEnv(gym.Env):
    """A gymnasium env over the project's own open_drawer env (``bench.episode.make_env``): the
    observation is :func:`features`, the action the normalised delta of :class:`DeltaController`,
    the reward :func:`shaped_reward`. An episode ends at success (terminated) or after the task's
    ``max_steps`` (truncated). Reset seeds come from ``seed`` (one per episode, in order)."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "open_drawer", setting: str = "id", stream: str = "id", seed: int = 0,
                 control: ControlConfig = ControlConfig(), reward: RewardConfig = RewardConfig(),
                 max_steps: int | None = None, reconfiguration_freq: int = 0):
        from bench.episode import make_env

        self.env = make_env(task, setting, stream, reconfiguration_freq=reconfiguration_freq)
        self.u = self.env.unwrapped
        self.max_steps = int(max_steps or self.u.max_steps)
        self.ctrl = DeltaController(control)
        self.rcfg = reward
        self.observation_space = gym.spaces.Box(-5.0, 5.0, (N_FEATURES,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (N_ACTIONS,), np.float32)
        self._seeds = np.random.default_rng(seed)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
        s = int(self._seeds.integers(0, 2**31 - 1))
        self.env.reset(seed=s)
        self.snap = Snapshot(self.u)
        self.ctrl.reset(self.snap)
        self.t = 0
        return features(self.snap, self.ctrl), {"episode_seed": s}

    def step(self, action):
        a = self.ctrl.step(self.snap, action)
        _, _, _, _, info = self.env.step(a)
        self.t += 1
        self.snap = Snapshot(self.u)
        success = bool(info["success"][0])
        reward = shaped_reward(self.snap, self.rcfg, success)
        truncated = self.t >= self.max_steps and not success
        return features(self.snap, self.ctrl), reward, success, truncated, {"is_success": success}

    def close(self):
        self.env.close()
