"""The seed plan: which episodes each kind of run plays, kept apart so that no two kinds share one.

- training: a run with seed s seeds its envs from ``TRAINING_SEED_STRIDE * s`` (s <= ``MAX_TRAINING_SEED``);
- evaluations during training: ``EVALUATION_SEED + i``, above every training seed;
- measurements (the board's scores): ``draw_seeds``, from the operating system's entropy at the
  moment of measuring, in [2^31, 2^32): above both, and unknown to anyone beforehand, so a
  policy cannot have been fitted to them. They are recorded with the returns, so a measurement
  can be repeated exactly.
"""

from __future__ import annotations

import secrets
from collections.abc import Iterable

from kpbench.errors import InvalidArgumentError

EVALUATION_SEED = 1_000_000_000
TRAINING_SEED_STRIDE = 1_000
MAX_TRAINING_SEED = EVALUATION_SEED // TRAINING_SEED_STRIDE - 1
MEASUREMENT_SEEDS = range(2**31, 2**32)  # numpy and dm_control take seeds below 2^32


def draw_seeds(count: int, taken: Iterable[int] = ()) -> list[int]:
    """``count`` distinct seeds from ``MEASUREMENT_SEEDS``, none of them in ``taken``, drawn with
    ``secrets`` (the OS's entropy): nobody, the measurer included, knows them before they are drawn."""
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise InvalidArgumentError(f"draw_seeds needs a whole number of seeds >= 1, not {count!r}")
    seen, drawn = set(taken), []  # a list: the seeds in the order drawn
    while len(drawn) < count:
        seed = MEASUREMENT_SEEDS.start + secrets.randbelow(len(MEASUREMENT_SEEDS))
        if seed not in seen:
            seen.add(seed)
            drawn.append(seed)
    return drawn
