"""DP3 (Ze et al. 2024): configuration and network; the method and its policy are
``baselines.methods.DP3`` / ``DP3Policy``."""

from baselines.dp3.configuration_dp3 import DP3Config
from baselines.dp3.modeling_dp3 import EMA, DP3Model, farthest_point_sample, fps, make_scheduler

__all__ = ["DP3Config", "DP3Model", "EMA", "farthest_point_sample", "fps", "make_scheduler"]
