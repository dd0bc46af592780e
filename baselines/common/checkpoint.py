"""Checkpoints of the trained baselines: save, load (refusing a mismatch), resume, the loss curve.

``train`` of a baseline trains for ``config.train_steps × profile.train_scale`` steps
(:func:`n_train_steps`), saves ``model.pt`` (weights, normalisation statistics, the train config,
the step budget, the demo set) and the loss curve ``loss_curve.json`` (``[[step, mean loss over the
last log_every steps], ...]``) under :func:`bench.contract.checkpoint_dir`, and reloads that
checkpoint when it exists and was trained with the same configuration and budget (another one is
refused with :class:`CheckpointMismatch`). While it trains, :class:`TrainSnapshot` keeps a
resumable ``resume.pt`` beside it.

SID keeps its own checkpoint layout (``sid/method.py``: a directory with ``model.pt``,
``meta.json`` and ``curves.json``), which this module does not write.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from bench.atomic import atomic_path, write_json_atomic
from bench.contract import Profile
from bench.progress import progress as progress_bar

CHECKPOINT = "model.pt"
LOSS_CURVE = "loss_curve.json"
RESUME = "resume.pt"  # the training state of an unfinished run (see TrainSnapshot)
FORMAT = 1


class CheckpointMismatch(ValueError):
    """A checkpoint on disk was trained with another configuration than the one asked for."""


def save_checkpoint(directory: Path, payload: dict, curve: list) -> Path:
    """Write ``model.pt`` and ``loss_curve.json`` atomically (temp file, then rename)."""
    path = directory / CHECKPOINT
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    write_json_atomic(directory / LOSS_CURVE, {"method": payload["method"], "task": payload.get("task"),
                                              "demo_set": payload.get("demo_set"), "steps": payload["steps"],
                                              "train_s": payload.get("train_s"), "config": payload["config"],
                                              "curve": curve}, indent=None)
    return path


def load_checkpoint(directory: Path, method: str, train_config: dict, steps: int | None = None) -> dict | None:
    """The checkpoint in ``directory`` if there is one; raises :class:`CheckpointMismatch` when it
    belongs to another method, configuration or step budget."""
    path = Path(directory) / CHECKPOINT
    if not path.exists():
        return None
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != FORMAT or ckpt.get("method") != method:
        raise CheckpointMismatch(f"{path}: not a {method} checkpoint of format {FORMAT} "
                                 f"(found {ckpt.get('method')!r}, format {ckpt.get('format')!r}); delete it to retrain")
    stored = json.loads(json.dumps(ckpt["config"]))
    wanted = json.loads(json.dumps(train_config))
    if stored != wanted:
        diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
        raise CheckpointMismatch(f"{path}: trained with another {method} config (differs in {', '.join(diff)}); "
                                 "delete it to retrain or use the config it was trained with")
    if steps is not None and ckpt["steps"] != steps:
        raise CheckpointMismatch(f"{path}: trained for {ckpt['steps']} steps, this run asks for {steps}; delete it to retrain")
    return ckpt


class TrainSnapshot:
    """Resumable training. Every ``every`` steps the whole training state (weights, optimiser,
    schedule, EMA, both RNGs, the epoch order, the loss curve) goes atomically to
    ``<directory>/resume.pt`` with the run's identity (method, train config, step budget, demo set);
    a run of the same identity resumes from it and reaches the same weights as one never stopped,
    and the final checkpoint removes it. A snapshot of another identity is ignored (overwritten)."""

    def __init__(self, directory: Path | None, method: str, cfg, n_steps: int, demos, every: int, log=print):
        self.path = Path(directory) / RESUME if directory is not None else None
        key = {"method": method, "config": cfg.train_dict(), "steps": n_steps, "demo_set": getattr(demos, "id", None)}
        self.key, self.every, self.log = json.loads(json.dumps(key)), max(1, every), log

    def load(self) -> dict | None:
        if self.path is None or not self.path.exists():
            return None
        state = torch.load(self.path, map_location="cpu", weights_only=False)  # our own file: numpy RNG state
        if state.get("key") != self.key:
            if self.log:
                self.log(f"{self.path}: a snapshot of another run; starting over")
            return None
        if self.log:
            self.log(f"resuming from {self.path} at step {state['step']}")
        return state

    def maybe_save(self, step: int, n_steps: int, state: Callable[[], dict]) -> None:
        """``state`` builds the training state; called only on a snapshot step (not every step)."""
        if self.path is None or step % self.every or step == n_steps:
            return
        with atomic_path(self.path) as tmp:
            torch.save({"key": self.key, "step": step, **state()}, tmp)

    def clear(self) -> None:
        if self.path is not None:
            self.path.unlink(missing_ok=True)


def rng_state(rng: np.random.Generator) -> dict:
    """The numpy generator's and torch's global RNG state, for a :class:`TrainSnapshot`."""
    return {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}


def set_rng_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])


class LossCurve:
    """Mean loss over each ``every`` steps → [(step, loss)]."""

    def __init__(self, every: int):
        self.every, self.points, self.acc = max(1, every), [], []

    def state(self) -> dict:
        return {"points": self.points, "acc": self.acc}

    def restore(self, state: dict) -> None:
        self.points, self.acc = [list(p) for p in state["points"]], list(state["acc"])

    def add(self, step: int, loss: float, last: bool) -> None:
        self.acc.append(loss)
        if len(self.acc) >= self.every or (last and self.acc):
            self.points.append([step, float(np.mean(self.acc))])
            self.acc = []


def n_train_steps(train_steps: int, profile: Profile) -> int:
    """The step budget of a profile: the config's steps × ``profile.train_scale``, at least 1."""
    return max(1, int(round(train_steps * profile.train_scale)))


def progress_printer(name: str, task: str):
    """Progress of a long training on stderr: on a terminal a bar (bench.progress) with the loss, rate
    and ETA; off one a line about every 10 % of the steps. Display only."""
    t0 = time.time()
    bar = None

    def progress(step: int, total: int, loss: float) -> None:
        nonlocal bar
        if bar is None:  # at the first step run (a resumed training starts past 1)
            bar = progress_bar(total, f"[{name}] {task} train", "step", initial=step - 1)
        bar.set_postfix_str(f"loss {loss:.4f}", refresh=False)
        bar.update(step - bar.n)
        if bar.disable and (step == total or step % max(1, total // 10) == 0):
            print(f"[{name}] {task}: step {step}/{total} loss {loss:.4f} ({time.time() - t0:.0f}s)", file=sys.stderr, flush=True)
        if step == total:
            bar.close()

    return progress
