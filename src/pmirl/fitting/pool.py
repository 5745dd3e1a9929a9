"""Independent L-BFGS fits on the machine's cores, in threads of one process.

A study's cross-validation makes dozens of small, independent fits of a few compiled objectives
(folds x module ablations). Threads suit them: the compiled objective (XLA) runs without
Python's global lock, the threads share the process's compiled functions (no compilation per
worker, unlike worker processes), and each fit is deterministic, so the results are the same
bit for bit whatever the number of threads or their order (tested).

Not for CMA-ES with restarts: pycma then draws from NumPy's *global* random generator, which
threads would share (:func:`thread_safe`).

BLAS is held at one thread for the whole pool (:func:`pmirl._threads.single_threaded_blas`):
``threadpoolctl`` limits are process-wide, and one fit restoring them while another runs made
L-BFGS-B's inner loop 300 times slower (measured).

The number of threads: ``PMIRL_THREADS`` (an integer; 1: one fit after another in the calling
thread), else the cores this process may use. Threads still take turns on the interpreter lock
for the optimizers' Python between XLA calls: units large enough to pay for a process's start
run in processes instead (:func:`default_processes`, ``PMIRL_PROCESSES``;
:func:`pmirl.parallel.map_units`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from pmirl._threads import single_threaded_blas

T = TypeVar("T")
R = TypeVar("R")

THREADS_ENV = "PMIRL_THREADS"
"""Environment variable: threads for independent fits (1: serial)."""
PROCESSES_ENV = "PMIRL_PROCESSES"
"""Environment variable: processes for a study's large units (:func:`default_processes`)."""


def _count(name: str, environ) -> int | None:
    """The whole number >= 1 in ``environ[name]``, or None where it is unset or blank."""
    value = environ.get(name)
    if value is None or not value.strip():
        return None
    try:
        count = int(value)
    except ValueError:
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}") from None
    if count < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    return count


def usable_cores() -> int:
    """The number of cores this process may run on (its CPU affinity where known)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def default_threads(environ=os.environ) -> int:
    """``PMIRL_THREADS`` if set, else :func:`usable_cores`."""
    threads = _count(THREADS_ENV, environ)
    return usable_cores() if threads is None else threads


def default_processes(n_units: int, large: bool, environ=os.environ) -> int:
    """Processes for ``n_units`` independent units: ``PMIRL_PROCESSES`` if set, else the cores
    (:func:`default_threads`, so ``PMIRL_THREADS=1`` keeps everything in one thread) where the
    work is ``large`` (a process costs ~2 s to start), else 1; at most ``n_units``."""
    processes = _count(PROCESSES_ENV, environ)
    if processes is None:
        processes = default_threads(environ) if large else 1
    return max(1, min(processes, n_units))


def thread_safe(method: str, restarts: int = 0) -> bool:
    """Whether fits by ``method`` may run in threads: L-BFGS, and CMA-ES without restarts (its
    draws then come from a generator of the fit's own, :func:`pmirl.fitting.cmaes.fit_cmaes`;
    with restarts pycma reseeds NumPy's global generator, which threads would share)."""
    return method == "lbfgs" or (method == "cmaes" and not restarts)


@single_threaded_blas
def thread_map(
    fn: Callable[[T], R],
    items: Iterable[T],
    threads: int | None = None,
    done: Callable[[], None] | None = None,
) -> list[R]:
    """``[fn(item) for item in items]`` on ``threads`` threads (default :func:`default_threads`).

    Results are in the items' order; ``done`` (a progress callback) is called once per result,
    from the calling thread. An exception in ``fn`` is raised here, after the pool stopped.
    """
    items: Sequence[T] = list(items)
    threads = default_threads() if threads is None else int(threads)
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    done = done or (lambda: None)
    if threads == 1 or len(items) < 2:
        out = []
        for item in items:
            out.append(fn(item))
            done()
        return out
    with ThreadPoolExecutor(max_workers=min(threads, len(items))) as pool:
        out = []
        for result in pool.map(fn, items):
            out.append(result)
            done()
        return out
