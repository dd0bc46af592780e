"""``sb3-ppo``: a Stable-Baselines3 PPO agent trained on privileged state for open_drawer — a
privileged RL reference row, evaluated by ``bench run`` like any method.

It reads simulator state (the TCP's and the handle's poses, the drawer joint) through the episode's
env, exactly as the scripted expert does, and is trained with a shaped reward computed from that
state (:mod:`sb3_ppo_bench.drawer_env`). It is therefore marked ``privileged``: a reference for what
RL reaches with full state at a modest budget, not a method comparable with the perception methods.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from importlib.metadata import version

import numpy as np
import torch

from bench.atomic import atomic_path, write_json_atomic
from bench.contract import EpisodeContext, Method, Profile, checkpoint_dir
from sb3_ppo_bench.drawer_env import ControlConfig, DeltaController, DrawerDeltaEnv, RewardConfig, Snapshot, features

SUPPORTED_TASKS = ("open_drawer",)
NO_DEMOS = "none"  # bench.evaluator.NO_DEMOS: the demo-set id of a method without demos
MODEL_FILE = "model.zip"


@dataclass(frozen=True)
class PPOConfig:
    """PPO's hyper-parameters (stable_baselines3.PPO's names) and the paper-profile budget."""

    total_timesteps: int = 100_000  # at train_scale 1.0 (paper; training success flat from ≈ 50k); quick 25k
    min_timesteps: int = 2_048  # the floor of a scaled budget (two rollouts): smoke (0.02 × 100k) gets this
    n_steps: int = 1_024
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -0.5
    net_arch: tuple = (128, 128)
    seed: int = 0  # PPO's seed (python, numpy, torch) and the training env's placement seeds
    train_setting: str = "id"  # the training env: bench.episode.make_env(task, train_setting, train_stream)
    train_stream: str = "id"
    reconfiguration_freq: int = 0  # training env only (no scene rebuild per reset: 4x faster resets)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    def timesteps(self, profile: Profile) -> int:
        return max(self.min_timesteps, int(round(self.total_timesteps * profile.train_scale)))


def check_task(task: str) -> None:
    if task not in SUPPORTED_TASKS:
        raise ValueError(f"sb3-ppo supports only the task {', '.join(SUPPORTED_TASKS)!s} "
                         f"(its action space, features and shaped reward are open_drawer's), not {task!r}")


class SB3PPOPolicy:
    """The trained PPO actor (deterministic: the Gaussian's mean) behind the same featuriser and
    delta controller it was trained with; returns the absolute ``pd_ee_pose`` action."""

    def __init__(self, model, control: ControlConfig):
        self.model = model
        self.ctrl = DeltaController(control)
        self.u = None
        self.steps = 0

    def reset(self, episode: EpisodeContext) -> None:
        self.u = episode.env.unwrapped  # privileged: the sim state, as the expert reads it
        self.ctrl.reset(Snapshot(self.u))
        self.steps = 0

    def act(self, obs) -> np.ndarray:
        s = Snapshot(self.u)
        action, _ = self.model.predict(features(s, self.ctrl), deterministic=True)
        self.steps += 1
        return self.ctrl.step(s, action)

    def episode_stats(self) -> dict:
        return {"policy_steps": self.steps}


class SB3PPO(Method):
    name = "sb3-ppo"
    description = ("privileged RL reference: Stable-Baselines3 PPO on sim state with a shaped, privileged reward "
                   "(open_drawer only; TCP-delta + gripper actions)")
    observations = ("state",)
    demos = None
    eval_streams = ("id", "workspace")
    privileged = True
    perception = "privileged-state"

    def __init__(self, ppo: PPOConfig | None = None, control: ControlConfig | None = None,
                 reward: RewardConfig | None = None):
        self.ppo = ppo or PPOConfig()
        self.control = control or ControlConfig()
        self.reward = reward or RewardConfig()

    def config(self) -> dict:
        return {"algo": "PPO", "stable_baselines3": version("stable-baselines3"), "ppo": self.ppo.to_dict(),
                "control": self.control.to_dict(), "reward": self.reward.to_dict(), "deterministic": True}

    def train(self, demos, task: str, profile: Profile) -> SB3PPOPolicy:
        check_task(task)
        from stable_baselines3 import PPO

        directory = checkpoint_dir(self, task, NO_DEMOS, profile)
        path = directory / MODEL_FILE
        if not path.exists():
            self._train(task, profile, directory)
        model = PPO.load(str(path), device="cpu")
        return SB3PPOPolicy(model, self.control)

    def _train(self, task: str, profile: Profile, directory) -> None:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback

        c = self.ppo
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        env = DrawerDeltaEnv(task, c.train_setting, c.train_stream, seed=c.seed, control=self.control,
                             reward=self.reward, reconfiguration_freq=c.reconfiguration_freq)
        log: list[dict] = []

        class Log(BaseCallback):
            def _on_rollout_end(self) -> None:
                buf = list(self.model.ep_info_buffer)
                succ = list(self.model.ep_success_buffer)
                log.append({"timesteps": int(self.num_timesteps), "episodes_in_window": len(buf),
                            "ep_rew_mean": float(np.mean([e["r"] for e in buf])) if buf else None,
                            "ep_len_mean": float(np.mean([e["l"] for e in buf])) if buf else None,
                            "success_rate": float(np.mean(succ)) if succ else None,
                            "wall_s": round(time.time() - t0, 1)})

            def _on_step(self) -> bool:
                return True

        t0 = time.time()
        try:
            n = c.timesteps(profile)
            model = PPO("MlpPolicy", env, n_steps=min(c.n_steps, n), batch_size=c.batch_size, n_epochs=c.n_epochs,
                        learning_rate=c.learning_rate, gamma=c.gamma, gae_lambda=c.gae_lambda, clip_range=c.clip_range,
                        ent_coef=c.ent_coef, vf_coef=c.vf_coef, max_grad_norm=c.max_grad_norm, seed=c.seed,
                        policy_kwargs={"net_arch": list(c.net_arch), "log_std_init": c.log_std_init},
                        device="cpu", verbose=0)
            model.learn(total_timesteps=n, callback=Log(), progress_bar=False)
            directory.mkdir(parents=True, exist_ok=True)
            with atomic_path(directory / MODEL_FILE, keep_suffix=True) as tmp:
                model.save(str(tmp))
            write_json_atomic(directory / "train_log.json", {
                "task": task, "profile": profile.name, "timesteps": int(model.num_timesteps),
                "wall_s": round(time.time() - t0, 1), "config": self.config(), "rollouts": log})
        finally:
            env.close()
            torch.set_num_threads(threads)


def read_train_log(task: str, profile: Profile, method: SB3PPO | None = None) -> dict:
    """The training log written beside the checkpoint (the per-rollout success rate and reward)."""
    m = method or SB3PPO()
    return json.loads((checkpoint_dir(m, task, NO_DEMOS, profile) / "train_log.json").read_text())
