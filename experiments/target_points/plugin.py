"""Experiment: SID-closed with `SIDConfig.n_target_points` 256 instead of 128 (the demos
store 256 wrist points a segment; the policy resamples them with replacement). Why: at hang_cup's
hang stage the rack's peg is a thin part of the target segment, so 128 resampled points leave few on
it. A model key: it trained its own checkpoint then; since 256 became the default (86147ea) it has
sid-closed's config under its own name and shares its checkpoint. Tuning seed 0 only; README.md here."""
from sid.method import SIDClosed


class ClosedTarget256(SIDClosed):
    name = "sid-closed-target256"
    overrides = {**SIDClosed.overrides, "n_target_points": 256}
