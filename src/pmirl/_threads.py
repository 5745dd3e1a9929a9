"""BLAS threading for small dense linear algebra.

The optimizers (L-BFGS-B's inner loop, profile likelihoods) and Bayesian IRL's policy
evaluation make many tiny BLAS calls. A multi-threaded OpenBLAS spends more time waking and
synchronising its threads than computing on them, and on a loaded 2-core machine this made
L-BFGS-B's ``setulb`` about 4 ms a call and Bayesian IRL chains 4 to 8 times slower (measured
here). :func:`single_threaded_blas` limits BLAS to one thread for the duration of a call,
without touching the process environment.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

from threadpoolctl import threadpool_limits

F = TypeVar("F", bound=Callable)


def single_threaded_blas(fn: F) -> F:
    """Decorator: run ``fn`` with BLAS limited to one thread."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
