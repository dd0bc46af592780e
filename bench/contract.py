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
from dataclasses import dataclass, field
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


@dataclass
class EpisodeContext:
    """What a policy learns about the episode it is reset to."""

    task: str
    setting: str
    stream: str
    index: int
    seed: int
    env: Any  # the (wrapped) gym env; only privileged methods (the expert) may read sim state through it
    rng: np.random.Generator = field(default=None)  # the only randomness a policy may use

    def __post_init__(self):
        if self.rng is None:
            self.rng = np.random.default_rng(self.seed)

    def object_model(self, key: str, n: int = 4096) -> np.ndarray:
        """Surface points (n, 3) of object ``key`` in its own frame, articulated parts at their current
        joint pose: the model a pose estimator is given (a CAD mesh for FoundationPose). Geometry only,
        never a pose; any method may read it (:mod:`bench.object_model`)."""
        if self.env is None:
            raise RuntimeError("this episode has no env, so no object models")
        from bench.object_model import object_model

        return object_model(self.env, key, n)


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
