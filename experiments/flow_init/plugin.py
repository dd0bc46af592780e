"""Experiment: SID-closed with the flow integration started at A⁰ = 0 (`SIDConfig.flow_init`
"zero", one deterministic chunk per observation) instead of A⁰ ~ N(0, I). Inference-only: the sid-closed
checkpoint is reused. Tuning seed 0 only (README.md here)."""
from sid.method import SIDClosed, SIDOpen


class ClosedZeroInit(SIDClosed):
    name = "sid-closed-zeroinit"
    overrides = {**SIDClosed.overrides, "flow_init": "zero"}


class OpenZeroInit(SIDOpen):
    name = "sid-open-zeroinit"
    overrides = {**SIDOpen.overrides, "flow_init": "zero"}
