"""An out-of-tree sid-bench method: Stable-Baselines3 PPO on privileged state (open_drawer)."""
