"""What the trained baselines (ACT, DP3) share, in one place so that each method file holds only its
own method: checkpoint save/load/resume (:mod:`baselines.common.checkpoint`), normalisation
statistics (:mod:`baselines.common.normalization`) and the demo / action representation
(:mod:`baselines.common.data`).

Imports go one way: ``baselines.<name>`` → ``baselines.common`` → ``bench``/``tasks``; nothing
here imports a method package, and ``bench`` never imports ``baselines``."""
