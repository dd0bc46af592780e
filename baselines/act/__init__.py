"""ACT (Zhao et al. 2023): configuration and network; the method and its policy are
``baselines.methods.ACT`` / ``ACTPolicy``."""

from baselines.act.configuration_act import ACTConfig
from baselines.act.modeling_act import ACTModel, TemporalEnsembler, act_loss

__all__ = ["ACTConfig", "ACTModel", "TemporalEnsembler", "act_loss"]
