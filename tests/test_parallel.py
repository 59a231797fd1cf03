"""looming.core.parallel: the same results in the same order wherever the units run; a failed
unit is reported and run once more; a second failure is one LoomingError; Ctrl-C stops the workers."""

from __future__ import annotations

import multiprocessing
import time

import pytest

# the units live in a module without pytest: each worker process imports it (pytest costs 0.2 s a process)
from parallel_units import always_fails, bad_input, flaky, square

from looming import LoomingError
from looming.core.parallel import ParallelConfig, UnitEvent, run_units


@pytest.mark.parametrize("workers", [1, 2])
def test_results_in_unit_order_and_a_failed_unit_is_reported_and_run_once_more(tmp_path, workers):
    events: list[UnitEvent] = []
    out = run_units(flaky, ((str(tmp_path), x) for x in range(5)), ParallelConfig(workers=workers), events.append)
    assert out == [0, 1, 4, 9, 16]
    failed = sorted(e.index for e in events if e.error)
    assert failed == [1, 3] and all(e.retrying for e in events if e.error)
    assert all("transient failure" in e.error for e in events if e.error)
    assert sorted(e.index for e in events if not e.error) == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_unit_that_fails_twice_stops_the_run_with_one_line(workers):
    with pytest.raises(LoomingError, match=r"unit ([01]) failed 2 times, last: RuntimeError: broken unit \1$") as exc:
        run_units(always_fails, [0, 1], ParallelConfig(workers=workers))  # (with two workers either may fail twice first)
    assert "\n" not in str(exc.value)


def test_bad_input_is_not_retried():
    events: list[UnitEvent] = []
    with pytest.raises(LoomingError, match="unit 0 has bad input"):
        run_units(bad_input, [0], ParallelConfig(workers=1), events.append)
    assert events == []


def test_ctrl_c_stops_the_worker_processes():
    def interrupt(ev: UnitEvent) -> None:
        raise KeyboardInterrupt

    before = set(multiprocessing.active_children())  # (another test's pool, still winding down, is not this run's)
    with pytest.raises(KeyboardInterrupt):
        run_units(square, range(50), ParallelConfig(workers=2), interrupt)
    # every worker this run started is gone within a few seconds (on a loaded machine a
    # terminated child can take a moment to be reaped)
    deadline = time.monotonic() + 10.0
    while (left := [p for p in multiprocessing.active_children() if p not in before]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert left == []


def test_bad_parallel_settings_are_one_line():
    with pytest.raises(LoomingError, match="--workers must be an integer >= 1"):
        ParallelConfig(workers=0)


def test_ray_missing_is_one_line(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(LoomingError, match=r"pip install 'looming\[cluster\]'"):
        run_units(square, [1], ParallelConfig(ray=True))


def test_bench_on_two_processes_gives_the_serial_rows():
    from looming.evaluation import bench as b

    cfg = b.BenchConfig(textures=("blobs",), slants_deg=(0.0,), conditions=("standard", "noise_blur"), end_mm=960.0, methods=("robust", "horn"))

    def rows(par):
        res = b.run_bench(cfg, parallel=par)
        return [{k: v for k, v in r.to_dict().items() if k != "ms_per_frame"} for r in res.rows], [
            {k: v for k, v in s.items() if k != "ms_per_frame"} for s in res.sequences
        ]

    serial = rows(ParallelConfig())
    assert len(serial[0]) == 4 and all(r["n_frames"] > 0 for r in serial[0])
    assert rows(ParallelConfig(workers=2)) == serial
