"""Reinforcement learning on kpbench tasks with rsl-rl (rsl-rl-lib): the VecEnv adapter.

``kpbench.rl.RslRlVecEnv`` imports torch, tensordict and rsl_rl on first access; importing the
package itself does not, so that ``kpbench train --help`` (which imports ``kpbench.rl.cli``)
answers at once. The env's import path never imports this package.
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kpbench.rl.vecenv import RslRlVecEnv


def __getattr__(name: str) -> Any:
    if name == "RslRlVecEnv":
        from kpbench.rl.vecenv import RslRlVecEnv

        return RslRlVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["RslRlVecEnv"]
