"""Experiment: sid-open re-planning every 4 steps instead of 8 (inference only; same checkpoint).

Why: the pnp_box ood trace (seed 0, index 6) shows the policy's descent to the flap ending ≈ 0.3 σ
(≈ 12 mm too high) off the demos, so the push rides over the flap's lip; a shorter executed part of
each chunk gives the policy more looks at the exact point cloud on the way down.
"""

from sid.method import SIDOpen


class SIDOpenExec4(SIDOpen):
    name = "sid-open-nexec4"
    description = "sid-open with n_exec 4 (experiment)"
    overrides = {**SIDOpen.overrides, "n_exec": 4}

