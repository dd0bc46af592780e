"""ACT (Zhao et al. 2023), laid out as LeRobot's policies: ``configuration_act.py`` (the config,
every value with its official source), ``modeling_act.py`` (the network), ``training_act.py`` (data
and training loop) and ``method_act.py`` (the ``act`` / ``act-te`` methods and their policy)."""

from baselines.act.configuration_act import ACTConfig
from baselines.act.modeling_act import ACTModel, TemporalEnsembler, act_loss

__all__ = ["ACTConfig", "ACTModel", "TemporalEnsembler", "act_loss"]
