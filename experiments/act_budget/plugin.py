"""Experiment (the flatness rule; README.md here): ACT with a 12 000-step budget instead of
ACTConfig.train_steps = 8000, everything else ACT's default. ACT trains at a constant learning rate
(the official imitate_episodes.py has no schedule), so its first 8000 steps re-run the default (up to
float round-off) and the question is only whether the loss flattens over the last 20 % of a longer
run that still fits the issue's 90-min cap (hang_cup: 0.417 s a step alone, 12 000 steps ≈ 83 min).
experiments/flatness_extrapolation/flatness.md is what suggested it."""
from dataclasses import replace

from baselines.act.configuration_act import ACTConfig
from baselines.act.method_act import ACT


class ACT12k(ACT):
    name = "act-12k"
    description = "ACT with 12 000 training steps (the default 8000); experiment on the flatness rule"

    def __init__(self, config: ACTConfig | None = None):
        super().__init__(config or replace(ACTConfig(), train_steps=12000))
