"""Methods the evaluator can run, by name. This module holds the built-in reference methods (the
scripted expert and its two ablations used to show that the protocol is not trivial).

A method is a :class:`MethodSpec`: a name, whether it reads privileged sim state, and a factory
``make_policy(task) -> policy`` whose policy follows the episode loop's contract
(``reset(ctx)``, ``act(obs)``; see :mod:`bench.episode`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import tasks


@dataclass(frozen=True)
class MethodSpec:
    name: str
    make_policy: Callable[[str], object]
    description: str
    privileged: bool = False
    id_trained: bool = False  # trained only on ID-region demos → runs the @id stream (DESIGN.md §6)


class ExpertPolicy:
    """The task's scripted expert (privileged state), with or without re-planning."""

    def __init__(self, task: str, replan: bool = True):
        self.task, self.replan = task, replan
        self.expert = None

    def reset(self, ctx) -> None:
        self.expert = tasks.get_task(self.task).make_expert(ctx.env, replan=self.replan)

    def act(self, obs) -> dict:
        action = self.expert.act(obs)
        return {"action": action, "terminate": self.expert.done}


class NominalReplayPolicy:
    """Replays, open loop, the expert's actions from the ID region's nominal placement (the
    control that shows ``ood`` is not solvable by memorising one trajectory)."""

    _cache: dict[str, list[np.ndarray]] = {}

    def __init__(self, task: str):
        self.task = task
        self.t = 0

    def reset(self, ctx) -> None:
        if self.task not in self._cache:
            self._cache[self.task] = nominal_expert_actions(self.task)
        self.t = 0

    def act(self, obs) -> dict:
        actions = self._cache[self.task]
        a = actions[min(self.t, len(actions) - 1)]
        self.t += 1
        return {"action": a, "terminate": self.t >= len(actions)}


def nominal_expert_actions(task: str, seed: int = 0) -> list[np.ndarray]:
    info = tasks.get_task(task)
    env = gym.make(info.env_id, placement="nominal")
    env.reset(seed=seed)
    ex = info.make_expert(env, replan=True)
    actions = []
    for _ in range(info.env_cls.max_steps):
        a = ex.act()
        actions.append(a)
        _, _, _, _, inf = env.step(a)
        if bool(inf["success"][0]) or ex.done:
            break
    env.close()
    return actions


BUILTIN_METHODS: dict[str, MethodSpec] = {
    m.name: m
    for m in (
        MethodSpec("expert", lambda task: ExpertPolicy(task, replan=True),
                   "scripted expert on privileged state, re-planning every step (the oracle row)", privileged=True),
        MethodSpec("expert-noreplan", lambda task: ExpertPolicy(task, replan=False),
                   "the expert executing its initial plan open loop (object poses frozen at step 0)", privileged=True),
        MethodSpec("expert-replay-nominal", lambda task: NominalReplayPolicy(task),
                   "open-loop replay of the expert's actions from the ID region's nominal placement", privileged=True),
    )
}


def get_method(name: str) -> MethodSpec:
    try:
        return BUILTIN_METHODS[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; choose from {', '.join(BUILTIN_METHODS)}") from None
