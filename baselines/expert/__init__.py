"""The scripted expert as methods (``expert``, ``expert-noreplan``, ``expert-replay-nominal``): no
configuration dataclass and no network, so the package holds only its method file."""

from baselines.expert.method_expert import (
    Expert,
    ExpertNoReplan,
    ExpertPolicy,
    ExpertReplayNominal,
    NominalReplayPolicy,
    nominal_expert_actions,
)

__all__ = ["Expert", "ExpertNoReplan", "ExpertPolicy", "ExpertReplayNominal", "NominalReplayPolicy", "nominal_expert_actions"]
