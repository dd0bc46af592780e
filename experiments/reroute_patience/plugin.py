"""Experiment: SID-closed with `SIDConfig.reroute_patience` 2 and 3 (after a policy chunk,
p_ID must stay ≤ ε_ID for that many queries in a row before Alg. 2 leaves the policy), against
hang_tape's closed-loop timeouts in the hang stage (field re-entries and Recoveries; README.md here).
Inference-only keys: the sid-closed checkpoint is reused. Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedPatience2(SIDClosed):
    name = "sid-closed-patience2"
    overrides = {**SIDClosed.overrides, "reroute_patience": 2}


class ClosedPatience3(SIDClosed):
    name = "sid-closed-patience3"
    overrides = {**SIDClosed.overrides, "reroute_patience": 3}
