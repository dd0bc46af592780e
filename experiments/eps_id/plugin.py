"""Experiment: SID-closed with a lower ID-confidence threshold ε_ID (Alg. 2's p_ID gate),
against hang_cup's closed-loop timeouts in `id` at seed 1000, where the field and the policy alternate
in the hang stage (README.md here). Inference-only keys: the sid-closed checkpoint is reused.
Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedEps03(SIDClosed):
    name = "sid-closed-eps03"
    overrides = {**SIDClosed.overrides, "eps_id": 0.3}


class ClosedEps015(SIDClosed):
    name = "sid-closed-eps015"
    overrides = {**SIDClosed.overrides, "eps_id": 0.15}


class ClosedStageField(SIDClosed):
    """Each stage's first decision slides with the field, as the open loop does; p_ID routes after."""
    name = "sid-closed-stagefield"
    overrides = {**SIDClosed.overrides, "stage_start_field": True}
