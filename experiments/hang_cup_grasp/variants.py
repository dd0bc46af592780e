"""Training variants for hang_cup's grasp offset (README.md here); each trains its own
checkpoint; tuning seed 0 only.

- ``*Track04``: ``SIDConfig.tracking_gain`` 0.4, the labels' targets lead by the part of each change
  the arm does not realise (sid/data.py; 0.4 measured with achieved.py here).
- ``*Linear``: the ID perturbation decays linearly (s = 1 − u) instead of by the cosine, so more
  augmented states are still a few mm off in the last steps before the reach end. Both shapes reach
  zero at the reach end, as the paper's Appendix B asks.
"""
from sid.method import SIDClosed, SIDOpen


class ClosedTrack04(SIDClosed):
    name = "sid-closed-track04"
    overrides = {**SIDClosed.overrides, "tracking_gain": 0.4}


class OpenTrack04(SIDOpen):
    name = "sid-open-track04"
    overrides = {**SIDOpen.overrides, "tracking_gain": 0.4}


class ClosedLinear(SIDClosed):
    name = "sid-closed-linear"
    overrides = {**SIDClosed.overrides, "id_schedule": "linear"}


class OpenLinear(SIDOpen):
    name = "sid-open-linear"
    overrides = {**SIDOpen.overrides, "id_schedule": "linear"}
