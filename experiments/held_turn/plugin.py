"""Experiment: SID-closed whose first Recovery, when it starts with an object in hand, goes to the start
look pose turned -30 deg about the TCP's y (the turn of experiments/recovery_turns/, scoped by
SIDConfig.recovery_turns_when = "holding"). Tuning seed 0 only. Now sid-closed's default config (the same
method_config; only the name, and so the hash, differ)."""
from sid.method import SIDClosed


class ClosedHeldTurn(SIDClosed):
    name = "sid-closed-heldturn"
    overrides = {**SIDClosed.overrides, "recovery_turns": ((0.0, -0.52, 0.0),), "recovery_turns_when": "holding"}
