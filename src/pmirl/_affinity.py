"""Computing on one thread: XLA and BLAS started while the process is bound to one core.

XLA's CPU client and OpenBLAS size their thread pools by the cores the process may use when
they start. Where the parallelism is pmirl's own (the demo's lanes in threads and processes),
their extra threads only wait for each other: the 22-subject demo took 94 to 102 CPU seconds
with one XLA thread against 118 to 125 with two, on the 2-core machine (2026-12-17,
``docs/speed.md``). And XLA splits its sums by its thread count, so one thread gives the same
numbers on every machine.

:func:`unbind` starts them (a first computation) and then lets every thread of the process run
on the given cores again: the pools keep their one thread, and the system runs the threads
wherever a core is free (bound to one core, a process shares that core with the others' work
while another core may sit idle). :func:`start_jax_on_one_thread` does both in a running
process whose JAX has not computed yet (``pmirl demo`` on no more cores than its lanes,
:data:`pmirl.experiments.demo.LANES`); a started process binds itself
before it imports anything (:mod:`pmirl._spawn`, ``one_thread``): it loads this file on its
own, so the module imports nothing at its top but ``os``.
"""

from __future__ import annotations

import os


def bind_to_one_core() -> set[int] | None:
    """Bind the calling thread to the last core it may use; the cores it could use before, or
    None where the system cannot (no ``sched_setaffinity``, or refused)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cores = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {max(cores)})
    except OSError:
        return None
    return cores


def unbind(cores: set[int]) -> None:
    """Start what counts the cores (JAX's CPU client and its first computation, SciPy's BLAS),
    then let every thread of this process run on ``cores`` again."""
    import jax
    import scipy.linalg  # noqa: F401  (SciPy's own OpenBLAS)

    jax.numpy.ones((2, 2)).dot(jax.numpy.ones(2)).block_until_ready()
    for thread in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(thread), cores)
        except OSError:  # a thread that has ended since
            pass


def jax_started() -> bool:
    """Whether JAX's backends have started in this process (True where it cannot tell)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):
        return True


def start_jax_on_one_thread() -> bool:
    """Start JAX's CPU client with one thread (module docstring) where it has not started yet;
    whether it did. A process whose JAX has computed already keeps its threads."""
    if jax_started():
        return False
    cores = bind_to_one_core()
    if cores is None:
        return False
    unbind(cores)
    return True
