"""pmirl._spawn: one call in a fresh process, its result or its exception back."""

import os
import subprocess
import sys
import time

import pytest

from pmirl._spawn import SpawnError, spawned


def test_the_call_runs_in_another_process_and_returns_its_result():
    assert spawned(os.getpid).result(timeout=60) != os.getpid()
    assert spawned(divmod, 17, 5).result(timeout=60) == (3, 2)


def test_an_exception_of_the_call_is_raised_here():
    with pytest.raises(ValueError, match="invalid literal"):
        spawned(int, "x").result(timeout=60)


def test_a_process_that_dies_without_a_result_is_a_spawn_error():
    with pytest.raises(SpawnError, match="exited with 3"):
        spawned(os._exit, 3).result(timeout=60)


def test_what_the_call_prints_does_not_corrupt_its_result():
    assert spawned(print, "to standard error").result(timeout=60) is None


def test_a_script_without_a_main_guard_is_not_run_again(tmp_path):
    """multiprocessing's spawn would import the caller's main module in the child again."""
    script = tmp_path / "script.py"
    script.write_text(
        "import os\nfrom pmirl._spawn import spawned\n"
        "print('parent', os.getpid(), spawned(os.getpid).result(timeout=60))\n"
    )
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.count("parent") == 1, out.stdout


def test_the_process_imports_this_pmirl():
    """The child runs the same code as the caller (this pmirl's folder first on its path)."""
    import pmirl

    assert spawned(eval, "__import__('pmirl').__file__").result(timeout=60) == pmirl.__file__


def test_the_process_ends_with_its_caller(tmp_path):
    """A caller that exits without waiting (interrupted, failed) leaves no process behind."""
    pid_file = tmp_path / "pid"
    child_code = (
        f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(600)"
    )
    script = tmp_path / "script.py"
    script.write_text(
        "import os, time\n"
        "from pmirl._spawn import spawned\n"
        f"spawned(exec, {child_code!r})\n"
        f"while not os.path.exists({str(pid_file)!r}) or not open({str(pid_file)!r}).read():\n"
        "    time.sleep(0.2)\n"
    )
    subprocess.run([sys.executable, str(script)], timeout=120, check=True)
    child = int(pid_file.read_text())
    for _ in range(50):  # the child notices within about a second
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.kill(child, 9)
    raise AssertionError("the started process outlived its caller")


def test_progress_reported_in_the_process_reaches_the_caller():
    from pmirl.parallel import unit_share

    ticks = []
    future = spawned(unit_share, divmod, [(17, 5), (9, 2)], 1, False, progress=ticks.append)
    assert future.result(timeout=60) == [(3, 2), (4, 1)]
    assert ticks == [1, 1]  # one step per unit (pmirl._spawn.report_progress)


def test_a_failing_progress_callback_is_raised_by_result_not_lost():
    from pmirl.parallel import unit_share

    def broken(_n):
        raise RuntimeError("the bar is closed")

    future = spawned(unit_share, divmod, [(17, 5), (9, 2)], 1, False, progress=broken)
    with pytest.raises(RuntimeError, match="the bar is closed"):
        future.result(timeout=60)


def test_stop_ends_the_process():
    future = spawned(time.sleep, 600)
    time.sleep(0.5)
    future.stop()
    with pytest.raises(SpawnError, match="exited with -9"):
        future.result(timeout=60)
    future.stop()  # ended already: nothing to do


def test_a_prestarted_process_preloads_and_takes_one_call():
    """Prestarted starts the interpreter and imports its preloaded modules before the call
    (a module that cannot be imported ends it); the call runs there, once; a process left
    unused is ended when its block exits."""
    from pmirl._spawn import Prestarted

    with Prestarted(("json", "pmirl.fitting")) as process:
        assert process.call(os.getpid).result(timeout=120) != os.getpid()
        with pytest.raises(RuntimeError, match="one call"):
            process.call(os.getpid)
    with pytest.raises(SpawnError, match="exited with 1"):
        Prestarted(("no_such_module_here",)).call(os.getpid).result(timeout=120)
    with Prestarted() as unused:
        child = unused._process
    assert child.wait(timeout=30) != 0  # killed, not left waiting for a call


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="no CPU affinity here")
def test_a_one_thread_process_starts_one_blas_thread_and_runs_on_every_core(monkeypatch):
    """``one_thread=True``: BLAS (and XLA) count one core when they start, and then the
    process may run on all the caller's cores again; without it BLAS counts them all."""
    from threadpoolctl import threadpool_info

    from pmirl._spawn import Prestarted

    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)  # the children count the cores (Dask sets some)

    def blas_threads(one_thread: bool) -> list[int]:
        with Prestarted(("scipy.linalg",), one_thread=one_thread) as process:
            info = process.call(threadpool_info).result(timeout=120)
        return [pool["num_threads"] for pool in info if pool["user_api"] == "blas"]

    def cores(one_thread: bool) -> set[int]:
        with Prestarted((), one_thread=one_thread) as process:
            return process.call(os.sched_getaffinity, 0).result(timeout=120)

    mine = os.sched_getaffinity(0)
    assert cores(True) == cores(False) == mine
    one = blas_threads(True)
    assert one and all(n == 1 for n in one)
    if len(mine) > 1:
        assert max(blas_threads(False)) > 1


def test_an_unpicklable_call_is_raised_here_and_its_process_ended():
    from pmirl._spawn import Prestarted

    with Prestarted() as process:
        child = process._process
        with pytest.raises(Exception, match="pickle"):
            process.call(os.getpid, lambda: None)
    assert child.wait(timeout=30) != 0
