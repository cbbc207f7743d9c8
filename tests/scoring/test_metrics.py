import numpy as np
import pytest

from kpbench.scoring import metrics


def test_point_estimates_against_direct_computation():
    cheetah, walker = np.array([10.0, 20, 30, 40, 90]), np.array([50.0, 60, 70, 80, 100])
    scores = [cheetah, walker]
    runs = np.sort(np.concatenate(scores))  # 10 runs: IQM drops int(2.5) = 2 from each end
    assert metrics.iqm(scores) == pytest.approx(runs[2:8].mean()) == pytest.approx(55.0)
    assert metrics.mean(scores) == pytest.approx((38 + 72) / 2)
    assert metrics.median(scores) == pytest.approx(np.median([38, 72]))
    assert metrics.optimality_gap(scores) == pytest.approx(np.mean(100 - runs))
    assert metrics.normalize([500, 1000]).tolist() == [50.0, 100.0]


def test_stratified_bootstrap_interval_equals_a_direct_loop():
    scores = [np.array([10.0, 20, 35]), np.array([60.0, 65, 90, 95])]
    point, low, high = metrics.bootstrap_interval(metrics.iqm, scores, reps=500, seed=3)
    rng = np.random.default_rng(3)
    replicates = []
    for _ in range(500):  # each task's runs resampled on their own: the stratified bootstrap
        resampled = [task[rng.integers(len(task), size=len(task))] for task in scores]
        pooled = np.sort(np.concatenate(resampled))
        replicates.append(pooled[1:6].mean())  # 7 runs: int(1.75) = 1 trimmed at each end
    assert point == pytest.approx(metrics.iqm(scores))
    assert (low, high) == pytest.approx(tuple(np.percentile(replicates, [2.5, 97.5])))
    assert low <= point <= high


def test_probability_of_improvement_counts_pairs_and_ties():
    x = [np.array([2.0, 4.0]), np.array([5.0])]
    y = [np.array([3.0, 4.0]), np.array([1.0])]
    # task 1: pairs (2>3 no, 2>4 no, 4>3 yes, 4=4 half) = 1.5/4; task 2: 1
    assert metrics.probability_of_improvement(x, y) == pytest.approx((1.5 / 4 + 1) / 2)
    same = [np.array([1.0, 2.0, 3.0])]
    assert metrics.probability_of_improvement(same, same) == pytest.approx(0.5)


def test_aggregate_is_deterministic_and_gives_every_metric():
    scores = [np.array([10.0, 50, 90]), np.array([20.0, 30, 40])]
    first, second = metrics.aggregate(scores, reps=200), metrics.aggregate(scores, reps=200)
    assert first == second and set(first) == {"IQM", "mean", "median", "optimality gap"}
