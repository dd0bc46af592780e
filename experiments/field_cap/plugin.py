"""Experiment: a shorter field call (`SIDConfig.field_step_cap` 40 / 60 against 120). Why: in
hang_tape `ood` at seed 1000 sid-closed's failures spent a median 159 field steps against 71 in its
successes, and 11 of its 19 failures had IK failures (`bench records regions`); the seed-0 trace of trial 18
(`python experiments/sid_trace/sid_trace.py --task hang_tape --setting ood --index 18 --seed 0`) slid mid-hang
from step 227 to the cap at 346 with the TCP held in place (a target beyond reach), then timed out.
Inference-only: the sid-closed checkpoint is reused. Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedFieldCap40(SIDClosed):
    name = "sid-closed-cap40"
    overrides = {**SIDClosed.overrides, "field_step_cap": 40}


class ClosedFieldCap60(SIDClosed):
    name = "sid-closed-cap60"
    overrides = {**SIDClosed.overrides, "field_step_cap": 60}
