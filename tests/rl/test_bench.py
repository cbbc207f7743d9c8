import time
from pathlib import Path

import pytest

from kpbench.rl import bench


def _spinners() -> int:
    """Processes running the busy load's loop, read from /proc."""
    count = 0
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            count += b"while True: pass" in cmdline.read_bytes()
        except OSError:  # gone meanwhile
            pass
    return count


def _spinners_soon(expected: int, seconds: float = 5.0) -> int:
    """The count once it reaches ``expected`` or ``seconds`` pass: a new process shows its own
    command line only after its exec, moments after Popen returns."""
    deadline = time.monotonic() + seconds
    while (count := _spinners()) != expected and time.monotonic() < deadline:
        time.sleep(0.05)
    return count


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="reads processes from /proc")
def test_the_busy_load_holds_a_core_while_it_lasts_and_not_after():
    before = _spinners()
    with bench.load("busy"):
        assert _spinners_soon(before + 1) == before + 1
    assert _spinners() == before
    with bench.load("idle"):
        assert _spinners() == before
    with pytest.raises(ValueError, match="load 'half' is not one of"):
        with bench.load("half"):
            pass


def test_the_table_shows_each_load_and_thread_count():
    rows = [
        bench.Row("cheetah-joints-v0", "sync", 8, load, threads, 2000.0, 0.7, 0.7, 10000.0)
        for load in bench.LOADS
        for threads in (1, 2)
    ]
    lines = bench.table(rows).splitlines()
    assert "load" in lines[0] and "threads" in lines[0]
    assert [line.split()[3:5] for line in lines[2:6]] == [["idle", "1"], ["idle", "2"], ["busy", "1"], ["busy", "2"]]
