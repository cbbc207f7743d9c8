import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kpbench import software, timing


def test_a_sleeping_loop_runs_at_about_the_rate_its_sleep_allows():
    calls = {"slow": [], "fast": []}

    def slow(i):  # 10 ms a call, 3 units each: at most 300 units/s
        calls["slow"].append(i)
        time.sleep(0.01)

    slow_rate, fast_rate = timing.rates([(slow, 3), (calls["fast"].append, 1)], seconds=0.4, repeats=2, chunk=1)
    # sleep never returns early, so 300/s is a hard ceiling; the floor is loose: a busy machine
    # only makes the loop slower
    assert 60 < slow_rate <= 300 * 1.001
    assert fast_rate > 10 * slow_rate
    for indices in calls.values():  # one running index per loop, warm-up included
        assert indices == list(range(len(indices)))


def test_the_clock_is_read_every_chunk_calls_after_chunk_warm_up_calls():
    seen = []

    def step(i):
        seen.append(i)
        time.sleep(0.002)

    (rate,) = timing.rates([(step, 1)], seconds=0.03, repeats=3, chunk=4)
    # 4 warm-up calls, then whole chunks of 4 in each of the 3 windows, at least one chunk each
    assert len(seen) % 4 == 0 and len(seen) >= 4 + 3 * 4 and seen == list(range(len(seen)))
    assert 0 < rate <= 500 * 1.001


def test_steal_fraction_is_the_steal_column_s_share_of_the_elapsed_ticks():
    before = [100, 0, 50, 800, 0, 0, 0, 10, 0, 0]
    after = [160, 0, 70, 880, 0, 0, 0, 30, 0, 0]  # 180 ticks passed, 20 of them stolen
    assert timing.steal_fraction(before, after) == pytest.approx(20 / 180)
    assert timing.steal_fraction(before, before) == 0.0  # no time passed
    assert timing.steal_fraction([0] * 10, [0] * 10) == 0.0  # /proc/stat unreadable
    readings = timing.cpu_times()
    assert len(readings) >= 8 and all(isinstance(x, int) for x in readings)


def test_the_report_names_machine_and_software_then_settings_then_rows(tmp_path):
    path = timing.write_report(tmp_path / "bench.json", [{"x": 1.5}], seconds_per_config=2.0)
    report = json.loads(path.read_text())
    assert list(report) == ["machine", "software", "seconds_per_config", "rows"]
    assert report["machine"] == timing.machine()
    assert set(report["machine"]) == {"platform", "cpu", "simd", "cpus", "python"}
    assert report["software"] == software.versions() and report["rows"] == [{"x": 1.5}]
    assert [p.name for p in tmp_path.iterdir()] == ["bench.json"]


def test_the_machine_names_its_cpu_and_widest_simd_level_so_a_run_can_be_traced():
    # A seed's training run is repeatable to the bit on the same kind of CPU only (README, Reference PPO).
    described = timing.machine()
    assert described["cpus"] == os.cpu_count() and described["python"] == platform.python_version()
    assert described["simd"] in (*timing.SIMD_LEVELS, None)
    if Path("/proc/cpuinfo").is_file():
        cpuinfo = Path("/proc/cpuinfo").read_text()
        assert described["cpu"] and described["cpu"] in cpuinfo
        if platform.machine() == "x86_64":  # every x86-64 CPU of the last decade has AVX at least
            assert described["simd"] in ("avx512f", "avx2", "avx") and described["simd"] in cpuinfo.split()


def test_the_module_loads_by_path_without_kpbench_as_the_raw_dm_control_loop_loads_it():
    script = (
        "import importlib.util, sys\n"
        "spec = importlib.util.spec_from_file_location('kpbench_timing', sys.argv[1])\n"
        "timing = sys.modules[spec.name] = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(timing)\n"
        "rate = timing.rates([(lambda i: None, 1)], 0.05, 1)[0]\n"
        "print(rate > 0, any(name.split('.')[0] == 'kpbench' for name in sys.modules))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script, timing.__file__], capture_output=True, text=True, timeout=60, check=True
    )
    assert result.stdout.split() == ["True", "False"]
