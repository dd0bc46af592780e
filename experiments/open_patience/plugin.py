"""Experiment: SID-open with the closed loop's termination rule (SIDConfig.term_from
"patience": a planned end one step ahead cuts the chunk, and only term_patience such queries in a
row, or an end planned at step 0, end the stage) instead of "first". Tuning seed 0 only."""
from sid.method import SIDOpen


class OpenPatience(SIDOpen):
    name = "sid-open-patience"
    overrides = {**SIDOpen.overrides, "term_from": "patience"}
