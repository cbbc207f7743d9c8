import numpy as np
import pytest

from kpbench.scoring import board, metrics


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
    # Each task's runs resampled on their own (the stratified bootstrap): one draw of all 500
    # replicates per task, replicate r being row r of every task's draw.
    drawn = [task[rng.integers(len(task), size=(500, len(task)))] for task in scores]
    replicates = []
    for r in range(500):
        pooled = np.sort(np.concatenate([task[r] for task in drawn]))
        replicates.append(pooled[1:6].mean())  # 7 runs: int(1.75) = 1 trimmed at each end
    assert point == pytest.approx(metrics.iqm(scores))
    assert (low, high) == pytest.approx(tuple(np.percentile(replicates, [2.5, 97.5])))
    assert low <= point <= high


def test_every_metric_on_all_replicates_at_once_equals_it_on_each_one():
    rng = np.random.default_rng(5)
    scores, other = [rng.uniform(0, 110, 3), rng.uniform(0, 110, 5)], [rng.uniform(0, 110, 4), rng.uniform(0, 110, 2)]
    replicates = metrics.resample(scores, 50, rng)
    others = metrics.resample(other, 50, rng)
    assert [r.shape for r in replicates] == [(50, 3), (50, 5)]
    for name, fn in metrics.METRICS.items():
        batched = fn(replicates)
        one_by_one = [fn([task[r] for task in replicates]) for r in range(50)]
        assert batched.shape == (50,) and np.allclose(batched, one_by_one, rtol=0, atol=1e-12), name
    batched = metrics.probability_of_improvement(replicates, others)
    one_by_one = [
        metrics.probability_of_improvement([t[r] for t in replicates], [t[r] for t in others]) for r in range(50)
    ]
    assert np.allclose(batched, one_by_one, rtol=0, atol=1e-12)


def test_aggregate_resamples_once_for_every_metric():
    scores = [np.array([10.0, 50, 90]), np.array([20.0, 30, 40, 45])]
    together = metrics.aggregate(scores, reps=300, seed=7)
    for name, fn in metrics.METRICS.items():  # the same replicates as each metric's own interval
        assert together[name] == metrics.bootstrap_interval(fn, scores, reps=300, seed=7), name


def test_the_replicates_are_drawn_once_per_task_not_once_per_replicate():
    class Counting:  # a Generator whose draws are counted
        def __init__(self) -> None:
            self.rng, self.sizes = np.random.default_rng(0), []

        def integers(self, high, size):
            self.sizes.append(size)
            return self.rng.integers(high, size=size)

    rng = Counting()
    metrics.resample([np.ones(3), np.ones(4)], metrics.BOOTSTRAP_REPS, rng)
    assert rng.sizes == [(metrics.BOOTSTRAP_REPS, 3), (metrics.BOOTSTRAP_REPS, 4)]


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


# --- against rliable itself (Agarwal et al. 2021), on the same (runs x tasks) score matrices ---

# Point estimates: equal up to float rounding. The two sum in other orders (scipy's trim_mean
# partitions where kpbench sorts; numpy's mean over a matrix axis adds row by row), so they may
# differ in the last bit or two: 1e-12 on a 0-100 scale is far below any printed digit.
POINT_TOLERANCE = 1e-12
# Intervals: the same percentiles of the same bootstrap distribution, drawn from two random
# streams. With REPS replicates on each side, the share of rliable's replicates below kpbench's
# bound has a standard deviation of about sqrt(2 * 0.025 * 0.975 / REPS) = 0.003 (0.3 percentile
# points); kpbench's bound must lie within 1.25 points (4 standard deviations) of rliable's
# 2.5th (97.5th) percentile. Ties make the distribution lumpy, which a window in percentiles
# (not in score) allows for.
REPS = 5000
WINDOW = 1.25
MATRICES = {  # (runs, tasks): few seeds, as on the board; one of whole tens, so full of ties
    "5x4": np.random.default_rng(1).uniform(0, 110, (5, 4)),
    "3x2": np.random.default_rng(2).uniform(20, 90, (3, 2)),
    "10x3, ties": np.round(np.random.default_rng(3).uniform(0, 120, (10, 3)), -1),
}


@pytest.fixture
def seeded_numpy():
    """rliable draws its replicates from numpy's global generator."""
    state = np.random.get_state()
    np.random.seed(0)
    yield
    np.random.set_state(state)


def _tasks(matrix: np.ndarray) -> list[np.ndarray]:
    return [matrix[:, task] for task in range(matrix.shape[1])]


def _rliable_aggregates(matrix: np.ndarray) -> np.ndarray:
    from rliable import metrics as rliable

    return np.array(
        [
            rliable.aggregate_iqm(matrix),
            rliable.aggregate_mean(matrix),
            rliable.aggregate_median(matrix),
            rliable.aggregate_optimality_gap(matrix, gamma=metrics.OPTIMAL_SCORE),
        ]
    )


def _assert_within_window(kpbench_interval, rliable_replicates: np.ndarray) -> None:
    _, low, high = kpbench_interval
    for bound, percentile in ((low, 2.5), (high, 97.5)):
        lowest, highest = np.percentile(rliable_replicates, [percentile - WINDOW, percentile + WINDOW])
        assert lowest - POINT_TOLERANCE <= bound <= highest + POINT_TOLERANCE, (bound, percentile, lowest, highest)


@pytest.mark.parametrize("shape", list(MATRICES))
def test_aggregates_and_their_intervals_match_rliable(shape, seeded_numpy):
    from rliable import library

    matrix = MATRICES[shape]
    expected = _rliable_aggregates(matrix)
    replicates = library.StratifiedBootstrap(matrix).apply(_rliable_aggregates, REPS)  # (REPS, 4)
    ours = metrics.aggregate(_tasks(matrix), reps=REPS)
    assert list(ours) == ["IQM", "mean", "median", "optimality gap"]  # the order of _rliable_aggregates
    for column, (name, interval) in enumerate(ours.items()):
        assert interval[0] == pytest.approx(expected[column], rel=0, abs=POINT_TOLERANCE), name
        _assert_within_window(interval, replicates[:, column])


def test_probability_of_improvement_and_its_interval_match_rliable(seeded_numpy):
    from rliable import library
    from rliable import metrics as rliable

    x, y = MATRICES["10x3, ties"], np.round(np.random.default_rng(4).uniform(0, 120, (6, 3)), -1)
    assert metrics.probability_of_improvement(_tasks(x), _tasks(y)) == pytest.approx(
        rliable.probability_of_improvement(x, y), rel=0, abs=POINT_TOLERANCE
    )
    for same in (x, MATRICES["5x4"]):  # rliable's special case: identical runs give exactly 0.5
        assert metrics.probability_of_improvement(_tasks(same), _tasks(same)) == pytest.approx(
            rliable.probability_of_improvement(same, same), rel=0, abs=POINT_TOLERANCE
        )
    replicates = library.StratifiedIndependentBootstrap(x, y).apply(
        lambda a, b: np.array([rliable.probability_of_improvement(a, b)]), REPS
    )
    interval = metrics.bootstrap_interval(metrics.probability_of_improvement, _tasks(x), _tasks(y), reps=REPS)
    _assert_within_window(interval, replicates[:, 0])


def test_published_boards_use_rliable_s_default_number_of_replicates():
    import inspect

    from rliable import library

    default = inspect.signature(library.get_interval_estimates).parameters["reps"].default
    assert metrics.BOOTSTRAP_REPS == default == 50_000
    for function in (metrics.aggregate, metrics.bootstrap_interval, board.score):
        assert inspect.signature(function).parameters["reps"].default == default, function.__name__
