"""The method contract (docs/design.md §9): the one small module a method imports.

A method is a class with

- ``name`` (the name the CLI and the records use), ``description``;
- ``observations``: what its policy reads (the evaluator captures only those; see
  :mod:`bench.observations` for the names);
- ``demos``: a :class:`DemoRequest` (how many expert demonstrations, from which placement region),
  or ``None``;
- ``eval_streams``: the episode streams it is evaluated on in ``dynamic`` and ``clutter``
  (docs/design.md §6: methods trained on ID-region demos only run ``@id``; the others ``@workspace``);
- ``config()``: everything that defines it (hashed into every record's key), and
  ``train_config()``: the part that defines its training (methods with equal train configs and
  ``train_group`` share one checkpoint, e.g. SID-open and SID-closed);
- ``train(demos, task, profile) -> Policy``: ``demos`` is a :class:`bench.demos.DemoSet` (recorded
  by the evaluator when missing, then cached; read it with :class:`bench.dataset.DemoWindows`) or
  ``None`` for a method without demos.

A :class:`Policy` has ``reset(episode: EpisodeContext)`` and ``act(obs)``. ``act`` returns an action
(the controller's action vector), an (H, d) action chunk executed in order, or a dict
``{"action": ..., "terminate": bool}``. A policy draws randomness only from ``episode.rng``
(seeded by the evaluator from the episode seed; torch's global generator is seeded from it too).
Optionally ``episode_stats() -> dict`` adds method-specific fields (e.g. field steps, recoveries)
to the episode's record.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Profile:
    """How much work a run does: trials per cell and the training budget multiplier."""

    name: str
    trials: int
    train_scale: float
    description: str


PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (
        Profile("smoke", 2, 0.02, "tests and CI: seconds to minutes"),
        Profile("quick", 10, 0.25, "the default of `bench run`: minutes per cell"),
        Profile("paper", 50, 1.0, "the paper's 50 trials per cell and full training budgets"),
    )
}


def get_profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(f"unknown profile {name!r}; choose from {', '.join(PROFILES)}") from None


@dataclass(frozen=True)
class DemoRequest:
    """The demonstrations a method trains on: ``n`` successful expert episodes from ``placement``
    (``id``: the ID region, the paper's demonstration region; ``any``: the workspace)."""

    n: int
    placement: str = "id"


class PrivilegedAccess(PermissionError):
    """A non-privileged method asked for the simulator or its ground truth."""


class EpisodeContext:
    """What a policy learns about the episode it is reset to.

    Any method reads: the episode's identity (task, setting, stream, index, seed), ``rng`` (the only
    randomness a policy may use), ``object_model(key, n)`` (geometry, never a pose), and what a
    perception simulator needs from the scene: ``corrupt_segmentation`` (the setting's switch) and
    ``lookalike_of`` (which active distractor imitates which object key). Only a privileged method
    (the expert) reads the simulator itself through ``env``; for any other method the evaluator
    builds the context with ``privileged=False`` and ``env`` raises :class:`PrivilegedAccess`.
    """

    def __init__(self, task: str, setting: str, stream: str, index: int, seed: int, env: Any = None,
                 rng: np.random.Generator | None = None, privileged: bool = True):
        self.task, self.setting, self.stream, self.index, self.seed = task, setting, stream, index, seed
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.privileged = privileged
        self._env = env

    def __repr__(self) -> str:
        return (f"EpisodeContext({self.task!r}, {self.setting!r}, {self.stream!r}, index={self.index}, seed={self.seed}, "
                f"privileged={self.privileged})")

    @property
    def env(self) -> Any:
        """The (wrapped) gym env: the simulator, for a privileged method only."""
        if not self.privileged:
            raise PrivilegedAccess(f"episode.env is the simulator: only a privileged method may read it (task {self.task}); "
                                   "a policy reads its declared observations, episode.object_model and episode.lookalike_of")
        return self._env

    @property
    def corrupt_segmentation(self) -> bool:
        """Whether the setting's segmentation-corruption model is on (docs/design.md §7)."""
        from tasks.settings import get_setting

        return get_setting(self.setting).corrupt_segmentation

    @property
    def lookalike_of(self) -> list[str | None]:
        """Per active distractor of the episode, the object key it imitates, or None (scene geometry:
        a perception simulator's input, delivered by the evaluator; empty outside ``clutter``)."""
        from bench.object_model import lookalike_targets

        return lookalike_targets(self._env)

    def object_model(self, key: str, n: int = 4096) -> np.ndarray:
        """Surface points (n, 3) of object ``key`` in its own frame, articulated parts at their current
        joint pose: the model a pose estimator is given (a CAD mesh for FoundationPose). Geometry only,
        never a pose; any method may read it (:mod:`bench.object_model`)."""
        if self._env is None:
            raise RuntimeError("this episode has no env, so no object models")
        from bench.object_model import object_model

        return object_model(self._env, key, n)


@runtime_checkable
class Policy(Protocol):
    def reset(self, episode: EpisodeContext) -> None: ...

    def act(self, obs: dict) -> Any: ...


class Method:
    """Base class of a method; subclasses set the class attributes and implement :meth:`train`."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    observations: ClassVar[tuple[str, ...]] = ()
    demos: ClassVar[DemoRequest | None] = None
    eval_streams: ClassVar[tuple[str, ...]] = ("workspace",)
    privileged: ClassVar[bool] = False  # reads simulator state (the expert); never a learned method
    perception: ClassVar[str] = "n/a"  # how it perceives (recorded in every episode; docs/design.md §7)
    train_group: ClassVar[str] = ""  # methods with the same group and train_config share a checkpoint

    def config(self) -> dict:
        return {}

    def train_config(self) -> dict:
        return self.config()

    def train(self, demos, task: str, profile: Profile) -> Policy:
        raise NotImplementedError


def config_hash(obj: Any) -> str:
    """12 hex digits of the SHA-256 of a JSON-able object's canonical form."""
    blob = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def method_hash(method: Method) -> str:
    return config_hash({"name": method.name, "config": method.config(), "observations": list(method.observations),
                        "demos": None if method.demos is None else [method.demos.n, method.demos.placement]})


def cache_dir() -> Path:
    """Demos and checkpoints live here, never in git (``$SID_BENCH_CACHE`` overrides)."""
    return Path(os.environ.get("SID_BENCH_CACHE", Path.home() / ".cache" / "sid-bench"))


def checkpoint_dir(method: Method, task: str, demo_set_id: str, profile: Profile) -> Path:
    """Where ``method`` keeps its checkpoint for (task, demo set, profile): methods sharing a
    ``train_group`` and a ``train_config`` get the same directory, so they share one training."""
    group = method.train_group or method.name
    key = config_hash({"group": group, "train": method.train_config(), "task": task, "demos": demo_set_id,
                       "profile": [profile.name, profile.train_scale]})
    return cache_dir() / "checkpoints" / group / f"{task}-{key}"
