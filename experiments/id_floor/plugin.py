"""Experiment (not adopted, README.md here): SID-closed whose ID head is trained with positives past the
reach end at ≥ 1/4 of their trajectory's ID perturbation (SIDConfig.id_floor = 0.25: ≥ 1 cm / 3.75° of a
full 4 cm / 15° ξ) where the stage's target is not held. A new checkpoint (id_floor is in the
checkpoint key). Tuning seed 0 only; pair against sid-closed in the same run."""
from sid.method import SIDClosed


class ClosedIdFloor(SIDClosed):
    name = "sid-closed-idfloor"
    overrides = {**SIDClosed.overrides, "id_floor": 0.25}
