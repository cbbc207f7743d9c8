"""Aggregate metrics with 95% stratified-bootstrap confidence intervals, as rliable computes them
(Agarwal et al. 2021), on normalized scores (return / 1000 x 100).

Scores of one method in one track are a list of arrays, one per task, one entry per training
seed (tasks may have different numbers of seeds). IQM, the optimality gap and the probability of
improvement work on all runs; mean and median on the per-task means (median over tasks, as in
rliable). A bootstrap replicate resamples the runs of each task with replacement, independently
per task (stratified), so every replicate keeps every task. tests/scoring/test_metrics.py checks
all of it against rliable itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

Scores = Sequence[np.ndarray]  # one array of per-seed scores per task
BOOTSTRAP_REPS = 50_000  # rliable's default (get_interval_estimates); tests pass fewer
CONFIDENCE = 0.95
OPTIMAL_SCORE = 100.0  # normalized: a return of 1000


def normalize(returns) -> np.ndarray:
    """Returns as normalized scores: return / 1000 x 100 (both tasks' episodes score at most 1000)."""
    return np.asarray(returns, dtype=float) / 1000.0 * 100.0


def iqm(scores: Scores) -> float:
    """Interquartile mean of all runs: the mean of the middle 50% (int(n / 4) trimmed at each
    end, as ``scipy.stats.trim_mean(x, 0.25)`` does)."""
    runs = np.sort(np.concatenate(scores))
    cut = int(0.25 * len(runs))
    return float(runs[cut : len(runs) - cut].mean())


def mean(scores: Scores) -> float:
    """The mean over tasks of each task's mean score."""
    return float(np.mean([np.mean(task) for task in scores]))


def median(scores: Scores) -> float:
    """The median over tasks of each task's mean score."""
    return float(np.median([np.mean(task) for task in scores]))


def optimality_gap(scores: Scores) -> float:
    """How far below the optimal score runs fall on average (0 = all optimal)."""
    return float(np.mean(np.maximum(OPTIMAL_SCORE - np.concatenate(scores), 0.0)))


METRICS: dict[str, Callable[[Scores], float]] = {
    "IQM": iqm,
    "mean": mean,
    "median": median,
    "optimality gap": optimality_gap,
}


def probability_of_improvement(x: Scores, y: Scores) -> float:
    """P(X > Y): for each task the probability that a run of X beats a run of Y (ties count
    half: the Mann-Whitney U statistic over all pairs), averaged over tasks."""
    per_task = []
    for a, b in zip(x, y):
        wins = (a[:, None] > b[None, :]).mean() + 0.5 * (a[:, None] == b[None, :]).mean()
        per_task.append(wins)
    return float(np.mean(per_task))


def _resample(scores: Scores, rng: np.random.Generator) -> list[np.ndarray]:
    return [task[rng.integers(len(task), size=len(task))] for task in scores]


def bootstrap_interval(
    statistic: Callable[..., float], *scores: Scores, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> tuple[float, float, float]:
    """(point estimate, low, high): the statistic on the data and the 2.5th / 97.5th percentiles of
    it over ``reps`` stratified bootstrap replicates (each argument resampled independently)."""
    rng = np.random.default_rng(seed)
    point = statistic(*scores)
    replicates = [statistic(*(_resample(s, rng) for s in scores)) for _ in range(reps)]
    tail = (1 - CONFIDENCE) / 2 * 100
    low, high = np.percentile(replicates, [tail, 100 - tail])
    return point, float(low), float(high)


def aggregate(scores: Scores, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """Every metric of ``METRICS`` with its interval."""
    return {name: bootstrap_interval(fn, scores, reps=reps, seed=seed) for name, fn in METRICS.items()}
