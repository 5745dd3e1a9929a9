"""BLAS threading for small dense linear algebra.

The optimizers (L-BFGS-B's inner loop, profile likelihoods) and Bayesian IRL's policy
evaluation make many tiny BLAS calls. A multi-threaded OpenBLAS spends more time waking and
synchronising its threads than computing on them, and on a loaded 2-core machine this made
L-BFGS-B's ``setulb`` about 4 ms a call and Bayesian IRL chains 4 to 8 times slower (measured
here). :func:`single_threaded_blas` limits BLAS to one thread for the duration of a call,
without touching the process environment.

The limit is process-wide (threadpoolctl changes the libraries' settings, not a thread's), so
it is counted: the first call to enter sets it, nested calls and calls from other threads
while it holds only count (entering ``threadpool_limits`` costs about 4 ms, which a study paid
twice per fit), and the last to leave restores the libraries' settings. Two threads' own
``threadpool_limits`` would otherwise restore them while the other still ran a fit.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import TypeVar

from threadpoolctl import threadpool_limits

F = TypeVar("F", bound=Callable)


_lock = threading.Lock()
_state: dict = {"holders": 0, "limits": None}


def _enter() -> None:
    with _lock:
        if _state["holders"] == 0:
            _state["limits"] = threadpool_limits(limits=1, user_api="blas")
        _state["holders"] += 1


def _leave() -> None:
    with _lock:
        _state["holders"] -= 1
        if _state["holders"] == 0:
            _state["limits"].restore_original_limits()
            _state["limits"] = None


def single_threaded_blas(fn: F) -> F:
    """Decorator: run ``fn`` with BLAS limited to one thread (module docstring)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        _enter()
        try:
            return fn(*args, **kwargs)
        finally:
            _leave()

    return wrapper  # type: ignore[return-value]
