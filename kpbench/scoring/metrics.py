"""Aggregate metrics with 95% stratified-bootstrap confidence intervals, as rliable computes them
(Agarwal et al. 2021), on normalized scores (return / 1000 x 100).

Scores of one method in one track are a list of arrays, one per task, one entry per training
seed (tasks may have different numbers of seeds). IQM, the optimality gap and the probability of
improvement work on all runs; mean and median on the per-task means (median over tasks, as in
rliable). A bootstrap replicate resamples the runs of each task with replacement, independently
per task (stratified), so every replicate keeps every task. The replicates are drawn once, as
index arrays, and every metric runs on all of them in one numpy call: 50,000 replicates of a
board entry take a fraction of a second, where a Python loop over them took seconds per metric.
tests/scoring/test_metrics.py checks all of it against rliable itself.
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


# Every metric takes each task's runs along the last axis: 1-D arrays (the data) give a float,
# (replicates, runs) arrays (all bootstrap replicates at once) give one value per replicate.


def _value(result: np.ndarray) -> float | np.ndarray:
    return float(result) if np.ndim(result) == 0 else result


def iqm(scores: Scores) -> float | np.ndarray:
    """Interquartile mean of all runs: the mean of the middle 50% (int(n / 4) trimmed at each
    end, as ``scipy.stats.trim_mean(x, 0.25)`` does)."""
    runs = np.sort(np.concatenate(scores, axis=-1), axis=-1)
    cut = int(0.25 * runs.shape[-1])
    return _value(runs[..., cut : runs.shape[-1] - cut].mean(axis=-1))


def _task_means(scores: Scores) -> np.ndarray:
    return np.stack([np.mean(task, axis=-1) for task in scores], axis=-1)


def mean(scores: Scores) -> float | np.ndarray:
    """The mean over tasks of each task's mean score."""
    return _value(np.mean(_task_means(scores), axis=-1))


def median(scores: Scores) -> float | np.ndarray:
    """The median over tasks of each task's mean score."""
    return _value(np.median(_task_means(scores), axis=-1))


def optimality_gap(scores: Scores) -> float | np.ndarray:
    """How far below the optimal score runs fall on average (0 = all optimal)."""
    return _value(np.mean(np.maximum(OPTIMAL_SCORE - np.concatenate(scores, axis=-1), 0.0), axis=-1))


METRICS: dict[str, Callable[[Scores], float | np.ndarray]] = {
    "IQM": iqm,
    "mean": mean,
    "median": median,
    "optimality gap": optimality_gap,
}


def probability_of_improvement(x: Scores, y: Scores) -> float | np.ndarray:
    """P(X > Y): for each task the probability that a run of X beats a run of Y (ties count
    half: the Mann-Whitney U statistic over all pairs), averaged over tasks."""
    per_task = []
    for a, b in zip(x, y):
        a, b = np.asarray(a)[..., :, None], np.asarray(b)[..., None, :]
        per_task.append((a > b).mean(axis=(-2, -1)) + 0.5 * (a == b).mean(axis=(-2, -1)))
    return _value(np.mean(np.stack(per_task, axis=-1), axis=-1))


def resample(scores: Scores, reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``reps`` stratified bootstrap replicates of ``scores`` at once: for each task a
    (reps, runs) array of its runs drawn with replacement, independently per task and replicate."""
    return [np.asarray(task)[rng.integers(len(task), size=(reps, len(task)))] for task in scores]


def _interval(point: float, replicates: np.ndarray) -> tuple[float, float, float]:
    tail = (1 - CONFIDENCE) / 2 * 100
    low, high = np.percentile(replicates, [tail, 100 - tail])
    return point, float(low), float(high)


def bootstrap_interval(
    statistic: Callable[..., float | np.ndarray], *scores: Scores, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> tuple[float, float, float]:
    """(point estimate, low, high): the statistic on the data and the 2.5th / 97.5th percentiles of
    it over ``reps`` stratified bootstrap replicates (each argument resampled independently). The
    statistic takes the replicates all at once (runs along the last axis), as the metrics here do."""
    rng = np.random.default_rng(seed)
    return _interval(statistic(*scores), statistic(*(resample(s, reps, rng) for s in scores)))


def aggregate(scores: Scores, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """Every metric of ``METRICS`` with its interval, all from the same ``reps`` replicates."""
    replicates = resample(scores, reps, np.random.default_rng(seed))
    return {name: _interval(fn(scores), fn(replicates)) for name, fn in METRICS.items()}
