"""The reference PPO baselines' configs, installed as ``kpbench.baselines`` (see README.md here)."""
