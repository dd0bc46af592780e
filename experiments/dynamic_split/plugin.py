"""Experiment (issue 5; README.md here): which half of the `dynamic` setting breaks SID-closed on pour_water,
the external disturbance (env side) or the segmentation corruption it also turns on (policy side,
EpisodeContext.corrupt_segmentation)? Tuning seed 0 only.

- ``ClosedCleanSegments``: SID-closed whose canonicaliser sees the episode as uncorrupted; the env's
  disturbances are unchanged (the runner, not the policy, applies them).
- ``ClosedStepLatency``: the noisy oracle's latency one control step instead of one query.
- ``ClosedNoErosion`` / ``ClosedNoFragment`` / ``ClosedNoStray``: the corruption with one part off.
- ``ClosedTurns`` (experiments/recovery_turns/plugin.py) is re-used unchanged.
"""
import copy
from dataclasses import replace

from bench.contract import EpisodeContext
from sid.method import SIDClosed, SIDPolicy


class _Delegate:
    """An SIDPolicy behind the policy API; subclasses change one thing."""

    def __init__(self, inner: SIDPolicy):
        self.inner = inner

    def reset(self, episode: EpisodeContext) -> None:
        self.inner.reset(episode)

    def act(self, obs: dict) -> dict:
        return self.inner.act(obs)

    def episode_stats(self) -> dict:
        return self.inner.episode_stats()


class _UncorruptedPolicy(_Delegate):
    """Only the setting the canonicaliser is told about changes."""

    def reset(self, episode: EpisodeContext) -> None:
        clean = copy.copy(episode)
        clean.setting = "id"  # the canonicaliser reads corrupt_segmentation from the setting: off in "id"
        self.inner.reset(clean)


class _WrappedClosed(SIDClosed):
    """SID-closed's checkpoint and config; the episode's policy wrapped by :meth:`wrap`."""

    def wrap(self, policy: SIDPolicy):
        raise NotImplementedError

    def train(self, demos, task, profile):
        return self.wrap(super().train(demos, task, profile))


class ClosedCleanSegments(_WrappedClosed):
    name = "sid-closed-cleanseg"
    description = "experiment: SID-closed with the segmentation corruption off (disturbances unchanged)"

    def wrap(self, policy):
        return _UncorruptedPolicy(policy)


class _StepLatencyPolicy(_Delegate):
    """Corruption as the setting says; the noisy oracle's latency is one control step instead of one
    query: after every step the oracle's memory holds that step's true pose of every object, so a
    query after a gap (a Recovery's move, an 8-step chunk) sees the pose one step old, in the camera
    frame of one step ago, not the pose (and camera frame) of the previous query."""

    def act(self, obs: dict) -> dict:
        out = self.inner.act(obs)
        memory = self.inner.canon.oracle._last
        for key, T in obs["object_poses"]["objects"].items():
            memory[key] = T.copy()
        return out


class ClosedStepLatency(_WrappedClosed):
    name = "sid-closed-steplatency"
    description = "experiment: SID-closed with the noisy oracle's latency one control step, not one query"

    def wrap(self, policy):
        return _StepLatencyPolicy(policy)


class _OnePartOff(_Delegate):
    """Corruption as the setting says, with one part of the model switched off (``changes``: fields
    of sid.perception.CorruptionModel). The rng draws stay the same in number, so the other parts see
    the same random numbers as in sid-closed."""

    def __init__(self, inner: SIDPolicy, changes: dict):
        super().__init__(inner)
        self.changes = changes

    def reset(self, episode: EpisodeContext) -> None:
        self.inner.reset(episode)
        c = self.inner.canon.corruptor
        if c is not None:
            c.model = replace(c.model, **self.changes)


class _ClosedOnePartOff(_WrappedClosed):
    changes: dict = {}

    def wrap(self, policy):
        return _OnePartOff(policy, self.changes)


class ClosedNoErosion(_ClosedOnePartOff):
    name = "sid-closed-noerosion"
    description = "experiment: SID-closed, segmentation corruption without the mask erosion"
    changes = {"erosion_px": (0, 0)}


class ClosedNoFragment(_ClosedOnePartOff):
    name = "sid-closed-nofragment"
    description = "experiment: SID-closed, segmentation corruption without the dropped fragment"
    changes = {"p_fragment": 0.0}


class ClosedNoStray(_ClosedOnePartOff):
    name = "sid-closed-nostray"
    description = "experiment: SID-closed, segmentation corruption without the stray points"
    changes = {"stray_frac": (0.0, 0.0)}
