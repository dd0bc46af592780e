"""External disturbances (docs/design.md §6): declarative cases, applied by a wrapper from sim state.

A :class:`DisturbanceCase` says when it fires (a :class:`Trigger` on sim state: the TCP comes
within a distance of an object, or an object has been grasped and lifted), what it moves (an
object key: the target, or the receiving object), and by how much (distance and yaw ranges, drawn
per episode from the episode seed). It is applied kinematically over ``duration`` control steps
and never to a grasped object. Episode i of a stream uses case ``i mod n_cases``.

:class:`DisturbanceWrapper` wraps any env of this benchmark, so the evaluator applies the same
disturbance to every method: nothing here reads the method's state.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

from tasks.geometry import yaw_matrix


@dataclass(frozen=True)
class Trigger:
    kind: str  # "approach": TCP within `distance` (xy) of `object_key`, not grasped
    #           "lifted": `object_key` grasped and ≥ `distance` above its start height
    object_key: str
    distance: float
    after_stage: int = -1  # only once stages 0..after_stage have succeeded (sim-state checks)


@dataclass(frozen=True)
class DisturbanceCase:
    name: str
    trigger: Trigger
    object_key: str  # what is moved
    distance: tuple[float, float] = (0.05, 0.15)  # m, in a random xy direction
    angle: tuple[float, float] = (0.0, 0.0)  # rad, yaw about the object's vertical axis, random sign
    duration: int = 6  # control steps over which it is applied (≥ 5)


TRIGGER_KINDS = ("approach", "lifted")


@dataclass
class DisturbanceRecord:
    case: str
    object_key: str
    fired: bool = False
    step: int | None = None
    distance: float = 0.0  # m actually moved
    angle: float = 0.0  # rad actually rotated
    skipped: str | None = None  # why it did not fire, if it was due and could not

    def to_dict(self) -> dict:
        return asdict(self)


class DisturbanceWrapper(gym.Wrapper):
    """Fires the episode's disturbance case when its trigger holds. ``reset(seed=s, options=
    {"episode_index": i})`` picks case i mod n; magnitudes come from a RNG seeded by ``s``."""

    def __init__(self, env: gym.Env, cases: list[DisturbanceCase] | None = None):
        super().__init__(env)
        self.cases = list(cases if cases is not None else env.unwrapped.disturbance_cases)
        if not self.cases:
            raise ValueError(f"{env.unwrapped.task_id} declares no disturbance cases")
        for c in self.cases:
            if c.trigger.kind not in TRIGGER_KINDS:
                raise ValueError(f"unknown trigger kind {c.trigger.kind!r}")
            if c.duration < 5:
                raise ValueError("a disturbance is applied over ≥ 5 control steps")
        self.record: DisturbanceRecord | None = None

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        index = int(options.pop("episode_index", 0))
        obs, info = self.env.reset(seed=seed, options=options)
        self.case = self.cases[index % len(self.cases)]
        rng = np.random.RandomState(((0 if seed is None else int(seed)) * 7 + 12345) % (2**32))
        self._dist = rng.uniform(*self.case.distance)
        self._dir = rng.uniform(0, 2 * np.pi)
        self._angle = rng.uniform(*self.case.angle) * rng.choice([-1.0, 1.0]) if self.case.angle[1] > 0 else 0.0
        self._rng = rng
        self.record = DisturbanceRecord(self.case.name, self.case.object_key)
        self._steps = 0
        self._applying: list[np.ndarray] | None = None
        self._progress = -1
        u = self.env.unwrapped
        self._z0 = {k: u.object_pose(k)[2, 3] for k in u.object_keys}
        info["disturbance"] = self.record.to_dict()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        u = self.env.unwrapped
        ss = info.get("stage_success")
        if ss is not None:
            flags = np.asarray(ss[0].cpu() if hasattr(ss, "cpu") else ss).reshape(-1)
            while self._progress + 1 < len(flags) and flags[self._progress + 1]:
                self._progress += 1
        if self._applying is not None:
            self._apply_next(u)
        elif not self.record.fired and self.record.skipped is None and self._triggered(u):
            self._start(u)
        info["disturbance"] = self.record.to_dict()
        return obs, reward, terminated, truncated, info

    # --------------------------------------------------------------------------------
    def _triggered(self, u) -> bool:
        t = self.case.trigger
        if self._progress < t.after_stage:
            return False
        T = u.object_pose(t.object_key)
        if t.kind == "approach":
            if u.is_grasped(t.object_key):
                return False
            return float(np.linalg.norm(u.tcp_pose()[:2, 3] - T[:2, 3])) < t.distance
        return u.is_grasped(t.object_key) and T[2, 3] - self._z0[t.object_key] > t.distance

    def _start(self, u) -> None:
        key = self.case.object_key
        if u.is_grasped(key):
            self.record.skipped = "grasped"
            return
        T0 = u.object_pose(key)
        goal = self._safe_goal(u, key, T0)
        if goal is None:
            self.record.skipped = "no_free_space"
            return
        n = self.case.duration
        poses = []
        for k in range(1, n + 1):
            a = k / n
            T = T0.copy()
            T[:2, 3] = T0[:2, 3] + a * (goal[:2, 3] - T0[:2, 3])
            T[:3, :3] = yaw_matrix(a * self._angle) @ T0[:3, :3]
            poses.append(T)
        self._applying = poses
        self.record.fired = True
        self.record.step = self._steps
        self.record.distance = float(np.linalg.norm(goal[:2, 3] - T0[:2, 3]))
        self.record.angle = float(self._angle)
        self._apply_next(u)

    def _safe_goal(self, u, key: str, T0: np.ndarray) -> np.ndarray | None:
        """A goal pose inside the object's workspace that overlaps no other object; the sampled
        direction first, then other directions at the same distance."""
        region = u.placement_spec.regions.get(key)
        r_self = u.object_shapes[key].footprint_radius()
        art = u.object_articulation.get(key)  # parts of the moved articulation move with it
        others = [(u.object_pose(k)[:2, 3], u.object_shapes[k].footprint_radius())
                  for k in u.object_shapes if k != key and not u.is_grasped(k)
                  and not (art is not None and getattr(u.objects[k], "articulation", None) is art)]
        for j in (0, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6, -6, 7, -7, 8, -8, 9, -9, 10, -10, 11, -11, 12):
            ang = self._dir + j * np.deg2rad(15.0)
            p = T0[:2, 3] + self._dist * np.array([np.cos(ang), np.sin(ang)])
            if region is not None:
                xmin, xmax, ymin, ymax = region.workspace
                if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
                    continue
            if any(np.linalg.norm(p - q) < r_self + r + 0.01 for q, r in others):
                continue
            goal = T0.copy()
            goal[:2, 3] = p
            return goal
        return None

    def _apply_next(self, u) -> None:
        key = self.case.object_key
        if u.is_grasped(key):  # never move a grasped object: stop where it is
            self._applying = None
            return
        u.set_object_pose(key, self._applying.pop(0))
        if not self._applying:
            self._applying = None
