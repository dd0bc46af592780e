"""Experiment: SID-closed with the 1st Recovery's look pose turned -30 deg about the TCP's y
(experiments/held_view_probe/held_view_pour_water.txt). Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedTurns(SIDClosed):
    name = "sid-closed-turn30"
    # "always": every stage's first Recovery turns (sid-closed's default is the turn scoped "holding", experiments/held_turn/)
    overrides = {**SIDClosed.overrides, "recovery_turns": ((0.0, -0.52, 0.0),), "recovery_turns_when": "always"}
