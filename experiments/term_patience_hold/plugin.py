"""Experiment: sid-closed with term_from "patience" and the closed loop's hold (README.md here; now the
closed loop's default)."""
from sid.method import SIDClosed


class SIDClosedHold(SIDClosed):
    name = "sid-closed-hold"
    overrides = {**SIDClosed.overrides, "term_from": "patience"}
