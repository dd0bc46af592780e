"""The scripted expert as a method (the oracle row of every table) and the two protocol controls
that show the protocol is not trivial: the expert without re-planning (``dynamic`` is not solvable
by executing the first plan) and an open-loop replay of the nominal ID episode (``ood`` is not
solvable by memorising one trajectory).

All three read privileged simulator state; they need no demos and no training.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import tasks
from bench.contract import EpisodeContext, Method, Profile


class ExpertPolicy:
    """The task's scripted expert, re-planning every step or executing its first plan."""

    def __init__(self, task: str, replan: bool = True):
        self.task, self.replan = task, replan
        self.expert = None

    def reset(self, episode: EpisodeContext) -> None:
        self.expert = tasks.get_task(self.task).make_expert(episode.env, replan=self.replan)

    def act(self, obs) -> dict:
        action = self.expert.act()
        return {"action": action, "terminate": self.expert.done}


class NominalReplayPolicy:
    """Replays, open loop, the expert's actions from the ID region's nominal placement."""

    def __init__(self, actions: list[np.ndarray]):
        self.actions = actions
        self.t = 0

    def reset(self, episode: EpisodeContext) -> None:
        self.t = 0

    def act(self, obs) -> dict:
        a = self.actions[min(self.t, len(self.actions) - 1)]
        self.t += 1
        return {"action": a, "terminate": self.t >= len(self.actions)}


def nominal_expert_actions(task: str, seed: int = 0) -> list[np.ndarray]:
    """The expert's actions on the task's nominal placement (the ID region's centre)."""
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


class Expert(Method):
    name = "expert"
    description = "scripted expert on privileged state, re-planning every step (the oracle row)"
    observations = ("state",)
    eval_streams = ("id", "workspace")
    privileged = True
    perception = "privileged-state"

    def config(self) -> dict:
        return {"replan": True}

    def train(self, demos, task: str, profile: Profile) -> ExpertPolicy:
        return ExpertPolicy(task, replan=True)


class ExpertNoReplan(Expert):
    name = "expert-noreplan"
    description = "the expert executing its initial plan open loop (object poses frozen at step 0)"

    def config(self) -> dict:
        return {"replan": False}

    def train(self, demos, task: str, profile: Profile) -> ExpertPolicy:
        return ExpertPolicy(task, replan=False)


class ExpertReplayNominal(Expert):
    name = "expert-replay-nominal"
    description = "open-loop replay of the expert's actions from the ID region's nominal placement"

    def config(self) -> dict:
        return {"replay": "nominal", "seed": 0}

    def train(self, demos, task: str, profile: Profile) -> NominalReplayPolicy:
        return NominalReplayPolicy(nominal_expert_actions(task, seed=0))
