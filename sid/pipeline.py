"""SID's inference pipelines (paper §III-E, Alg. 1 and 2; Appendix B "Stage transition").

One :class:`SIDController` per episode, queried every control step with the observation; it
returns one ``pd_ee_pose`` action (absolute EE target in the robot base) and a termination flag.

- Open loop (Alg. 1), per stage: slide with the motion field until ‖f‖ < ε_field (or the step
  cap), then run the policy until its termination dimension exceeds ε_term.
- Closed loop (Alg. 2), per policy query: if p_ID > ε_ID run the policy's chunk; else estimate the
  pose, and if its score > ε_pose slide with the field until ‖f‖ < ε_field, else Recovery (move to
  the episode's start look pose, the k-th of a stage shifted by ``recovery_shifts[k − 1]`` and
  turned by ``recovery_turns[k − 1]``, only while an object is held if ``recovery_turns_when`` is
  "holding") — at most ``max_recoveries`` per stage, after which the
  field runs on whatever pose there is, or the policy when there is none.
- Between stages the robot returns to the start look pose T_init and the keys advance.

The field is refused for a grasped object key: control goes to the policy. Policy chunks are
relative EE motions, each executed against the EE pose measured when it is applied (as recorded).
A pure decision function :func:`route` holds Alg. 2's branch logic (tested on its own).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sid.data import GRIPPER_DIM, TERM_DIM, grasp_odometry
from sid.motion_field import camera_motion_for, ee_motion_for
from sid.se3 import apply_twist
from tasks.geometry import ee_pose_action, rot6d_to_matrix, so3_exp, so3_log

GRIPPER_OPEN = 1.0
BINARY_LEVELS = (-GRIPPER_OPEN, GRIPPER_OPEN)  # SIDConfig.gripper_levels="binary"; the demos' levels include them


def gripper_command(sampled: float, current: float, band: float, levels: tuple[float, ...] = BINARY_LEVELS) -> float:
    """The gripper command from a sampled value: the nearest of ``levels`` (the commands the demos
    used, sorted; open +1 / closed −1 at least), since a value between them would half-close the
    fingers into a grasp the policy never saw. Hysteresis: a switch away from the current level
    needs the sample more than ``band`` past the midpoint between the two; band 0 = plain nearest."""
    new = min(levels, key=lambda v: abs(sampled - v))
    if band > 0 and new != current and abs(sampled - 0.5 * (current + new)) <= band:
        return current
    return new


def route(p_id: float, pose_ok: bool, score: float, grasped: bool, cfg, recoveries: int, slid: bool = False) -> str:
    """Alg. 2's branch for one decision: ``policy``, ``field`` or ``recovery``. ``slid``: the field
    has just converged here; sliding again would not move, so the policy runs (Alg. 2 would loop)."""
    if p_id > cfg.eps_id or grasped or slid:
        return "policy"
    if pose_ok and score > cfg.eps_pose:
        return "field"
    if recoveries < cfg.max_recoveries:
        return "recovery"
    return "field" if pose_ok else "policy"


def step_toward(T: np.ndarray, T_goal: np.ndarray, max_trans: float, max_rot: float) -> tuple[np.ndarray, bool]:
    """One bounded step of the EE from T toward T_goal (straight line, geodesic rotation)."""
    dp = T_goal[:3, 3] - T[:3, 3]
    w = so3_log(T_goal[:3, :3] @ T[:3, :3].T)
    n, a = np.linalg.norm(dp), np.linalg.norm(w)
    s = min(1.0, max_trans / max(n, 1e-9), max_rot / max(a, 1e-9))
    out = np.eye(4)
    out[:3, 3] = T[:3, 3] + s * dp
    out[:3, :3] = so3_exp(s * w) @ T[:3, :3]
    return out, s >= 1.0


@dataclass
class Stats:
    field_steps: int = 0
    policy_queries: int = 0
    recoveries: int = 0
    pose_dropouts: int = 0
    field_calls: int = 0
    field_capped: int = 0
    stages_terminated: int = 0
    loop_holds: int = 0  # term_from="patience": decisions the one-step-from-the-end loop kept on the policy
    patience_holds: int = 0  # SIDConfig.reroute_patience: low-p_ID decisions that kept the policy
    routes: dict = field(default_factory=lambda: {"policy": 0, "field": 0, "recovery": 0})
    # ‖f‖ (σ units) where each field call handed over to the policy, and the stage it was in: how
    # far from the demos' approach states the policy started (ε_field bounds it unless capped)
    handovers: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class SIDController:
    """The per-episode state machine of both pipelines (see the module docstring).

    ``canon(obs, key) -> Canonical``; ``field(x, k) -> σ-normalised step (6,)``;
    ``policy(canonical, width, stage, progress) -> chunk (H, 11) unnormalised``;
    ``id_fn(canonical, width, stage, progress) -> p_ID``; ``progress`` = :func:`grasp_odometry`
    from the EE pose where this stage's policy last closed the gripper."""

    def __init__(self, cfg, closed: bool, stage_keys: list[str], canon: Callable, field_fn: Callable,
                 policy_fn: Callable, id_fn: Callable, grip_levels: tuple[float, ...] = BINARY_LEVELS):
        self.cfg, self.closed, self.keys, self.grip_levels = cfg, closed, stage_keys, tuple(grip_levels)
        self.canon, self.field_fn, self.policy_fn, self.id_fn = canon, field_fn, policy_fn, id_fn
        self.stage = 0
        self.mode = "start"  # start | field | policy | return | recovery | done
        self.T_init: np.ndarray | None = None
        self.queue: list[np.ndarray] = []
        self.grip = GRIPPER_OPEN
        self.T_close: np.ndarray | None = None  # EE pose where the gripper last closed in this stage
        self.stage_popped = False  # a policy command has run in this stage (a close needs an open before it)
        self.t = 0  # control steps so far (act calls); t_close: the step of the close
        self.t_close = 0
        self.stage_recoveries = 0
        self.holding = False  # an object is in the gripper (the wrist cloud's grasped key), this step
        self.recovery_turned = True  # the current Recovery takes recovery_turns (SIDConfig.recovery_turns_when)
        self.field_count = 0
        self.slid = False  # the field converged at the current state and no policy step has run since
        self.low_run = 0  # queries in a row after a policy chunk with p_ID ≤ ε_ID (SIDConfig.reroute_patience)
        self.chunk_done = False  # this decision follows a policy chunk run to its end (not a Recovery or a stage start)
        self.return_steps = 0
        self.term_ahead: tuple | None = None  # ((step, stage), termination the last chunk predicted there)
        self.term_loop: tuple = ((-1, -1), 0)  # "patience": ((step, stage) of the next query, such queries in a row)
        self.stats = Stats()

    # ------------------------------------------------------------------ helpers
    def _hold(self, ee: np.ndarray) -> np.ndarray:
        return ee_pose_action(ee, self.grip)

    def _field_action(self, c, ee: np.ndarray, T_ee_c: np.ndarray) -> tuple[np.ndarray, float]:
        scale = np.array([self.cfg.sigma_p] * 3 + [self.cfg.sigma_r] * 3)
        u = self.field_fn(c.x, self.stage)
        v = u * scale
        x_next = apply_twist(c.x, v, self.cfg.alpha)
        T = ee_motion_for(camera_motion_for(c.x, x_next), T_ee_c)
        self.stats.field_steps += 1
        self.field_count += 1
        return ee_pose_action(ee @ T, self.grip), float(np.linalg.norm(u))

    def _progress(self, ee: np.ndarray) -> np.ndarray:
        return grasp_odometry(self.T_close, ee, self.t - self.t_close, self.cfg.progress_steps)

    def _decode(self, a: np.ndarray) -> tuple[np.ndarray, float, float]:
        T = np.eye(4)
        T[:3, 3] = a[:3]
        T[:3, :3] = rot6d_to_matrix(a[3:9])
        return T, float(a[GRIPPER_DIM]), float(a[TERM_DIM])

    def recovery_pose(self, k: int) -> np.ndarray:
        """Where the k-th Recovery of a stage (1-based) goes: T_init shifted by ``recovery_shifts[k − 1]``
        (base frame) and turned by ``recovery_turns[k − 1]`` (about the TCP) unless this Recovery
        started with nothing held and ``recovery_turns_when`` is "holding"."""
        T = self.T_init.copy()
        shifts, turns = self.cfg.recovery_shifts, (self.cfg.recovery_turns if self.recovery_turned else ())
        if 1 <= k <= len(shifts):
            T[:3, 3] += np.asarray(shifts[k - 1], dtype=np.float64)
        if 1 <= k <= len(turns):
            T[:3, :3] = T[:3, :3] @ so3_exp(np.asarray(turns[k - 1], dtype=np.float64))
        return T

    def _start_recovery(self) -> None:
        self.stage_recoveries += 1
        self.stats.recoveries += 1
        self.recovery_turned = self.cfg.recovery_turns_when == "always" or self.holding

    def _next_stage(self) -> None:
        self.stats.stages_terminated += 1
        self.stage += 1
        self.queue = []
        self.T_close, self.stage_popped = None, False
        self.stage_recoveries, self.low_run, self.chunk_done = 0, 0, False
        self.mode = "done" if self.stage >= len(self.keys) else "return"

    # ------------------------------------------------------------------ the loop
    def act(self, obs: dict) -> dict:
        pro = obs["proprio"]
        ee = np.asarray(pro["ee_pose"], dtype=np.float64)
        T_ee_c = np.asarray(obs["wrist_cloud"]["T_ee_c"], dtype=np.float64)
        if self.T_init is None:
            self.T_init = ee.copy()
        self.holding = obs["wrist_cloud"].get("grasped") is not None
        try:
            for _ in range(4):  # mode switches that act on this same observation
                out = self._act(obs, ee, T_ee_c, float(pro["gripper_width"]))
                if out is not None:
                    return out
            return {"action": self._hold(ee), "terminate": False}
        finally:
            self.t += 1

    def _act(self, obs, ee, T_ee_c, width) -> dict | None:
        cfg = self.cfg
        if self.mode == "done":
            return {"action": self._hold(ee), "terminate": True}
        if self.mode in ("return", "recovery"):
            goal = self.T_init if self.mode == "return" else self.recovery_pose(self.stage_recoveries)
            target, arrived = step_toward(ee, goal, cfg.look_speed, cfg.look_turn)
            self.return_steps += 1
            if (arrived and np.linalg.norm(ee[:3, 3] - goal[:3, 3]) < 0.01) or self.return_steps > 100:
                self.mode, self.return_steps, self.slid = "start", 0, False
                return None
            return {"action": ee_pose_action(target, self.grip), "terminate": False}
        key = self.keys[self.stage]
        if self.mode == "policy" and self.queue:
            return self._pop(ee)
        c = self.canon(obs, key)
        if self.mode == "field":
            if c.x is None:
                self.stats.pose_dropouts += 1
                self.mode = "recovery" if self.stage_recoveries < cfg.max_recoveries else "policy"
                if self.mode == "recovery":
                    self._start_recovery()
                return None
            action, norm = self._field_action(c, ee, T_ee_c)
            if norm < cfg.eps_field or self.field_count >= cfg.field_step_cap:
                self.stats.field_capped += int(norm >= cfg.eps_field)
                self.stats.handovers.append([self.stage, round(norm, 3)])
                self.mode, self.slid = "policy", True  # converged (or capped): hand over at this very state
                return None
            return {"action": action, "terminate": False}
        # mode start (a new stage or after a recovery) or policy with an empty queue: decide
        if not self.closed:
            if self.mode == "start":
                self.mode = "field" if (c.x is not None and not c.grasped) else "policy"
                self.field_count = 0
                self.stats.field_calls += int(self.mode == "field")
                if self.mode == "field":
                    return None
            return self._query(c, width, ee)
        if self._term_rule() == "patience" and self.term_loop[1] > 0 and self.term_loop[0] == (self.t, self.stage):
            # the last query planned this stage's end for this very step: the policy keeps the stage
            # while the loop lasts (the field would slide back from the end; see SIDConfig.term_from)
            self.stats.loop_holds += 1
            self.stats.routes["policy"] += 1
            self.mode = "policy"
            return self._query(c, width, ee)
        # SIDConfig.stage_start_field: no policy step yet in this stage → route as if OOD (slide first)
        first = cfg.stage_start_field and not self.stage_popped
        p_id = 0.0 if first else self.id_fn(c, width, self.stage, self._progress(ee))
        r = route(p_id, c.x is not None, c.score, c.grasped, cfg, self.stage_recoveries, self.slid)
        after_chunk, self.chunk_done = self.chunk_done, False
        if r != "policy" and after_chunk:  # SIDConfig.reroute_patience: the policy keeps the stage a while
            self.low_run += 1
            if self.low_run < cfg.reroute_patience:
                r = "policy"
                self.stats.patience_holds += 1
        if r != "policy" or p_id > cfg.eps_id:
            self.low_run = 0
        self.stats.routes[r] += 1
        if r == "policy":
            self.mode = "policy"
            return self._query(c, width, ee)
        if r == "field":
            self.mode, self.field_count = "field", 0
            self.stats.field_calls += 1
            return None
        self._start_recovery()
        self.mode = "recovery"
        return None

    def _term_rule(self) -> str:
        """SIDConfig.term_from for the stage running now ("ensemble-but-last" resolves per stage)."""
        if self.cfg.term_from != "ensemble-but-last":
            return self.cfg.term_from
        return "patience" if self.stage == len(self.keys) - 1 else "ensemble"

    def _query(self, c, width: float, ee: np.ndarray) -> dict:
        chunk = np.array(self.policy_fn(c, width, self.stage, self._progress(ee)), dtype=np.float64)
        self.slid = False
        self.stats.policy_queries += 1
        rule = self._term_rule()
        if rule == "ensemble" and self.term_ahead is not None and self.term_ahead[0] == (self.t, self.stage):
            # the chunk before this one ran to its end just now and predicted this step's termination too
            chunk[0, TERM_DIM] = 0.5 * (chunk[0, TERM_DIM] + self.term_ahead[1])
        queue = list(chunk[: self.cfg.n_exec])
        if rule != "chunk":  # see SIDConfig.term_from: a planned end cuts the chunk there
            later = [k for k in range(1, len(queue)) if queue[k][TERM_DIM] > self.cfg.eps_term]
            queue = queue[: later[0]] if later else queue
        if rule == "patience":  # queries in a row that each planned the end at step 1, not 0
            at, run = self.term_loop
            run = (run if at == (self.t, self.stage) else 0) + 1 if later[:1] == [1] else 0
            self.term_loop = ((self.t + 1, self.stage), run)
            if run >= self.cfg.term_patience:
                queue[0][TERM_DIM] = 1.0  # believe the end it keeps planning one step ahead (chunk is our copy)
        # the termination this chunk predicts for the step after its executed part (where the next query is)
        self.term_ahead = ((self.t + len(queue), self.stage), float(chunk[len(queue), TERM_DIM])) if len(queue) < len(chunk) else None
        self.queue = queue
        return self._pop(ee)

    def _pop(self, ee: np.ndarray) -> dict:
        T, grip, term = self._decode(self.queue.pop(0))
        new = gripper_command(grip, self.grip, self.cfg.gripper_band, self.grip_levels)
        # a close, as sid.data.close_steps counts it: this stage's policy commanded open, now closed
        # (pnp_box pushes its flap with fingers closed from the first step: that is no grasp)
        if self.stage_popped and self.grip > 0 > new:
            self.T_close, self.t_close = ee.copy(), self.t
        self.grip, self.stage_popped = new, True
        action = ee_pose_action(ee @ T, self.grip)
        if term > self.cfg.eps_term:
            self._next_stage()
            return {"action": action, "terminate": self.mode == "done"}
        if not self.queue and self.closed:
            self.mode, self.chunk_done = "start", True  # re-decide at the next query (Alg. 2 checks p_ID every query)
        return {"action": action, "terminate": False}

