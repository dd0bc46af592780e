"""DP3 (Ze et al. 2024), laid out as LeRobot's policies: ``configuration_dp3.py`` (the config,
every value with its official source), ``modeling_dp3.py`` (the network, EMA, FPS),
``training_dp3.py`` (data and training loop) and ``method_dp3.py`` (the ``dp3`` method and its
policy)."""

from baselines.dp3.configuration_dp3 import DP3Config
from baselines.dp3.modeling_dp3 import EMA, DP3Model, farthest_point_sample, fps, make_scheduler

__all__ = ["DP3Config", "DP3Model", "EMA", "farthest_point_sample", "fps", "make_scheduler"]
