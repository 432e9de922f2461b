"""A run's CPU time goes to the thread that spent it (`harness.lockstep.cpu_use`)."""
from __future__ import annotations

import threading
import time

from harness.lockstep.cpu_use import OTHER_THREADS, RunCpu


def _burn(cpu_s: float) -> None:
    """Spend `cpu_s` of this thread's CPU time from now."""
    end = time.thread_time() + cpu_s
    while time.thread_time() < end:
        sum(range(1000))


def test_a_worker_threads_cpu_is_its_own_row_and_the_waiting_loop_spends_almost_none():
    go, burned, release = threading.Event(), threading.Event(), threading.Event()

    def burner() -> None:
        go.wait()
        _burn(0.2)
        burned.set()
        release.wait()  # alive at `stop`, as the controller's workers are until the rig closes

    worker = threading.Thread(target=burner, name="burner")
    worker.start()
    cpu = RunCpu()
    cpu.start()
    go.set()
    burned.wait()  # the loop's thread blocks here: no CPU
    cpu.stop()
    release.set()
    worker.join()
    assert cpu.seconds["burner thread"] >= 0.2
    assert cpu.seconds["tick loop"] < 0.05
    assert cpu.seconds[OTHER_THREADS] < 0.05  # the process's CPU less the two rows: nothing else ran


def test_a_thread_started_during_the_run_counts_with_the_other_threads():
    cpu = RunCpu()
    cpu.start()
    late = threading.Thread(target=_burn, args=(0.1,), name="late")
    late.start()
    late.join()
    cpu.stop()
    assert "late thread" not in cpu.seconds
    assert cpu.seconds[OTHER_THREADS] >= 0.1
