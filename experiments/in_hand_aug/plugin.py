"""Experiment: SID-closed trained with the in-hand augmentation (`SIDConfig.in_hand_max_trans`
/ `in_hand_max_rot`, sid/data.py) at the tracking gain κ = 0.4, against hang_cup's hang-stage
failures (at the hang's first query the mug sits 4–7 mm / 4–15° off the demos' in-hand pose in the
traces). The range covers what the traces measured. Training keys: a new checkpoint. Tuning seed 0 only."""
from sid.method import SIDClosed


class ClosedInHand(SIDClosed):
    name = "sid-closed-inhand"
    overrides = {**SIDClosed.overrides, "in_hand_max_trans": 0.01, "in_hand_max_rot": 0.26}
