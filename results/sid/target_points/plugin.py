"""Session 45 experiment: SID-closed with `SIDConfig.n_target_points` 256 instead of 128 (the demos
store 256 wrist points a segment; the policy resamples them with replacement). Why: at hang_cup's
hang stage the rack's peg is a thin part of the target segment, so 128 resampled points leave few on
it. Trains its own checkpoint (a model key). Tuning seed 0 only; README.md here."""
from sid.method import SIDClosed


class ClosedTarget256(SIDClosed):
    name = "sid-closed-target256"
    overrides = {**SIDClosed.overrides, "n_target_points": 256}
