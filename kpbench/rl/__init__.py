"""Reinforcement learning on kpbench tasks with rsl-rl (rsl-rl-lib): the VecEnv adapter.

Importing this package imports torch, tensordict and rsl_rl; the env's import path never does.
"""

from kpbench.rl.vecenv import RslRlVecEnv

__all__ = ["RslRlVecEnv"]
