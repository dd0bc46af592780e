"""Probes of hang_cup's grasp offset (inference only: they share sid-closed's checkpoint).
Tuning seed 0 only; traced with experiments/sid_trace/sid_trace.py (README.md here)."""
from sid.method import SIDClosed


class ClosedExec4(SIDClosed):
    name = "sid-closed-exec4"
    overrides = {**SIDClosed.overrides, "n_exec": 4}


class ClosedEps06(SIDClosed):
    name = "sid-closed-eps06"
    overrides = {**SIDClosed.overrides, "eps_field": 0.06}
