"""Session 17 experiment (issue 5): which half of the `dynamic` setting breaks SID-closed on pour_water,
the external disturbance (env side) or the segmentation corruption it also turns on (policy side,
sid.method.CORRUPTED_SETTINGS)? Tuning seed 0 only.

- ``ClosedCleanSegments``: SID-closed whose canonicaliser sees the episode as uncorrupted; the env's
  disturbances are unchanged (the runner, not the policy, applies them).
- ``ClosedTurns`` (results/sid/recovery_turns/plugin.py) is re-used unchanged.
"""
from dataclasses import replace

from bench.contract import EpisodeContext
from sid.method import SIDClosed, SIDPolicy


class _UncorruptedPolicy:
    """Delegates to SIDPolicy; only the setting the canonicaliser is told about changes."""

    def __init__(self, inner: SIDPolicy):
        self.inner = inner

    def reset(self, episode: EpisodeContext) -> None:
        self.inner.reset(replace(episode, setting="id"))  # "id" is not in CORRUPTED_SETTINGS

    def act(self, obs: dict) -> dict:
        return self.inner.act(obs)

    def episode_stats(self) -> dict:
        return self.inner.episode_stats()


class ClosedCleanSegments(SIDClosed):
    name = "sid-closed-cleanseg"
    description = "experiment: SID-closed with the segmentation corruption off (disturbances unchanged)"

    def train(self, demos, task, profile):
        return _UncorruptedPolicy(super().train(demos, task, profile))


class _StepLatencyPolicy(_UncorruptedPolicy):
    """Corruption as the setting says; the noisy oracle's latency is one control step instead of one
    query: after every step the oracle's memory holds that step's true pose of every object, so a
    query after a gap (a Recovery's move, an 8-step chunk) sees the pose one step old, in the camera
    frame of one step ago, not the pose (and camera frame) of the previous query."""

    def reset(self, episode: EpisodeContext) -> None:
        self.inner.reset(episode)

    def act(self, obs: dict) -> dict:
        out = self.inner.act(obs)
        memory = self.inner.canon.oracle._last
        for key, T in obs["object_poses"]["objects"].items():
            memory[key] = T.copy()
        return out


class ClosedStepLatency(SIDClosed):
    name = "sid-closed-steplatency"
    description = "experiment: SID-closed with the noisy oracle's latency one control step, not one query"

    def train(self, demos, task, profile):
        return _StepLatencyPolicy(super().train(demos, task, profile))
