"""Session 16 experiment: SID-closed with the 1st Recovery's look pose turned -30 deg about the TCP's y
(session 13's probe, results/sid/held_view_pour_water.txt). Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedTurns(SIDClosed):
    name = "sid-closed-turn30"
    overrides = {**SIDClosed.overrides, "recovery_turns": ((0.0, -0.52, 0.0),)}
