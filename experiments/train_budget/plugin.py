"""Experiment: SID trained twice as long (`SIDConfig.train_steps` 8000 against the CPU budget's
4000; batch, learning rate and its cosine schedule as they are). Why: on the current hang_cup checkpoint
the flow loss still fell over the last 20 % of training (0.041 → 0.036, curves.json), and the policy misses
its own training labels by 5–8 mm rms over an executed chunk in the hang
(experiments/sid_fit_probe/sid_fit_probe.py --held). Training keys: a new checkpoint, shared by both
classes. Tuning seed 0 only (README.md here)."""
from sid.method import SIDClosed, SIDOpen


class ClosedSteps8k(SIDClosed):
    name = "sid-closed-8k"
    overrides = {**SIDClosed.overrides, "train_steps": 8000}


class OpenSteps8k(SIDOpen):
    name = "sid-open-8k"
    overrides = {**SIDOpen.overrides, "train_steps": 8000}
