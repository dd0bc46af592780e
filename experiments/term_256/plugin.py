"""Experiment (tuning seed 0 only): SID-closed with SIDConfig.term_from = "ensemble" (the first step's
termination averaged with what the previous chunk, run to its end, predicted for this step) instead of
"patience". On the 256-point multi_pnp_box checkpoint the closed loop never ends the open_box stage
(README.md here); "ensemble" is the rule measured earlier against this very "one step from the end" loop
on the 128-point config."""
from sid.method import SIDClosed


class ClosedEnsemble(SIDClosed):
    name = "sid-closed-termensemble"
    overrides = {**SIDClosed.overrides, "term_from": "ensemble"}


class ClosedEnsembleButLast(SIDClosed):
    """"ensemble" on every stage but the task's last, "patience" on the last; sid-closed's default since
    92c030b (the same method_config; only the name, and so the hash, differ)."""

    name = "sid-closed-termebl"
    overrides = {**SIDClosed.overrides, "term_from": "ensemble-but-last"}
