"""Scripted experts: privileged-state waypoint followers driving absolute ``pd_ee_pose`` targets.

A task's expert is a list of :class:`Phase` s. Each phase names a TCP target (a function of the
sim state, re-evaluated every control step when re-planning is on, so the expert follows a target
that a disturbance moves), a gripper command, a speed and a label (stage, kind). The commanded
pose moves toward the target at bounded linear/angular speed; a phase ends when the command has
arrived and the measured TCP is within tolerance (plus optional dwell steps for the gripper).

With ``replan=False`` every object pose the expert reads is frozen at the episode's first step:
the expert then executes its initial plan open-loop (the "re-planning off" control of issue 2).

Labels: ``kind`` is ``approach`` (the monotonic pre-contact part of a stage), ``interact`` or
``return`` (back to the episode's look pose between stages).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from tasks.geometry import ee_pose_action, inv

GRIPPER_OPEN = 1.0  # normalised pd_joint_pos action: +1 → 0.04 m per finger (open)
GRIPPER_CLOSED = -1.0  # −1 → −0.01 m (closed, squeezing)


@dataclass
class Phase:
    name: str
    stage: int
    kind: str  # approach | interact | return
    target: Callable[[ScriptedExpert], np.ndarray]  # world TCP pose 4×4
    gripper: float = GRIPPER_OPEN
    speed: float = 0.015  # m per control step (20 Hz → 0.3 m/s)
    rot_speed: float = np.deg2rad(6.0)  # rad per control step
    tol: float = 0.008  # m, measured TCP to target
    rot_tol: float = np.deg2rad(6.0)
    dwell: int = 0  # extra steps once arrived (gripper closing/opening)
    timeout: int = 120  # steps before the phase gives up waiting and moves on
    fallback: str | None = None  # phase to go back to if the target jumps away (re-planning)
    abort_dist: float = 0.04  # lateral jump of the target that triggers the fallback
    guard: Callable[[ScriptedExpert], bool] | None = None  # must hold during the phase (e.g. still grasped)
    on_guard_fail: str | None = None  # phase to go back to when the guard fails (e.g. pre-grasp)


class ScriptedExpert:
    """Runs a task's phases on an env (privileged: reads object poses from the sim)."""

    def __init__(self, env, phases: list[Phase], replan: bool = True):
        self.env = env.unwrapped
        self.phases = phases
        self.index = {p.name: i for i, p in enumerate(phases)}
        self.replan = replan
        self.reset()

    # -- sensing (frozen at the first step when re-planning is off)
    def pose(self, key: str) -> np.ndarray:
        if not self.replan:
            if key not in self._frozen:
                self._frozen[key] = self.env.object_pose(key)
            return self._frozen[key]
        return self.env.object_pose(key)

    def reset(self) -> None:
        self.i = 0
        self.steps_in_phase = 0
        self.arrived_steps = 0
        self.cmd: np.ndarray | None = None
        self._frozen: dict[str, np.ndarray] = {}
        self._goal0: np.ndarray | None = None
        self.memory: dict = {}  # per-episode scratch for phase targets (e.g. the in-hand offset)
        self.done = False

    @property
    def phase(self) -> Phase:
        return self.phases[min(self.i, len(self.phases) - 1)]

    def label(self) -> dict:
        p = self.phase
        return {"stage": p.stage, "phase": p.name, "kind": p.kind}

    def act(self, obs=None) -> np.ndarray:
        env = self.env
        tcp = env.tcp_pose()
        if self.cmd is None:
            self.cmd = tcp.copy()
            for key in env.object_keys:
                self.pose(key)  # freeze the initial state when re-planning is off
        p = self.phase
        if p.guard is not None and p.on_guard_fail and self.steps_in_phase > 2 and not p.guard(self):
            self._enter(self.index[p.on_guard_fail])
            self.memory.clear()
            p = self.phase
        goal = p.target(self)
        if self.replan and p.fallback and self._goal0 is not None:
            if np.linalg.norm(goal[:2, 3] - self._goal0[:2, 3]) > p.abort_dist:
                self._enter(self.index[p.fallback])
                p = self.phase
                goal = p.target(self)
        if self._goal0 is None:
            self._goal0 = goal.copy()
        self.cmd = _step_toward(self.cmd, goal, p.speed, p.rot_speed)
        arrived_cmd = np.allclose(self.cmd, goal, atol=1e-6)
        dpos = np.linalg.norm(tcp[:3, 3] - goal[:3, 3])
        drot = np.linalg.norm(Rotation.from_matrix(tcp[:3, :3].T @ goal[:3, :3]).as_rotvec())
        self.steps_in_phase += 1
        if arrived_cmd and ((dpos < p.tol and drot < p.rot_tol) or self.steps_in_phase > p.timeout):
            self.arrived_steps += 1
            if self.arrived_steps > p.dwell:
                self._enter(self.i + 1)
        gripper = p.gripper
        return ee_pose_action(inv(env.base_pose()) @ self.cmd, gripper)

    def _enter(self, i: int) -> None:
        self.i = i
        self.steps_in_phase = 0
        self.arrived_steps = 0
        self._goal0 = None
        if i >= len(self.phases):
            self.done = True


def _step_toward(cmd: np.ndarray, goal: np.ndarray, speed: float, rot_speed: float) -> np.ndarray:
    out = np.eye(4)
    d = goal[:3, 3] - cmd[:3, 3]
    n = np.linalg.norm(d)
    out[:3, 3] = goal[:3, 3] if n <= speed else cmd[:3, 3] + d * (speed / n)
    r0, r1 = Rotation.from_matrix(cmd[:3, :3]), Rotation.from_matrix(goal[:3, :3])
    ang = np.linalg.norm((r0.inv() * r1).as_rotvec())
    if ang <= rot_speed:
        out[:3, :3] = goal[:3, :3]
    else:
        out[:3, :3] = Slerp([0, 1], Rotation.concatenate([r0, r1]))(rot_speed / ang).as_matrix()
    return out


def tcp_at(p_world, R_world) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_world
    T[:3, 3] = p_world
    return T
