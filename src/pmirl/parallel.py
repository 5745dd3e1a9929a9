"""Independent work units (subjects, tasks, folds, replications) through Dask.

A study is many independent units of work. :func:`map_units` runs ``fn(unit, seed)`` for every
unit and returns the results in the units' order:

- on an existing Dask cluster (``scheduler="tcp://host:8786"``, or a ``distributed.Client``);
- on a local cluster of ``workers`` processes, one thread each (JAX and BLAS use their own
  threads);
- in this process, without Dask, when none is given (or ``workers=1``): the default; one
  unit after another, or on ``threads`` threads (:func:`pmirl.fitting.pool.thread_map`), or
  split over ``processes`` processes (this one and started ones, :mod:`pmirl._spawn`).

A command or a script chooses the cluster once for everything it runs with :func:`cluster`::

    with parallel.cluster(scheduler="tcp://host:8786"):   # or workers=2, or client=...
        study = fit_subjects(trials)                       # the groups run on the cluster

Every study-level loop of the package (the groups of :func:`pmirl.navigation.study.fit_subjects`
and :func:`pmirl.navigation.fit.fit_study`, the pooled task fits of Figures 4.4 and 4.5, the
tasks of :func:`pmirl.navigation.evaluate.evaluate_study`, the trials and subjects of Figure
4.7, the replications of parameter recovery) goes through :func:`map_units`, so it runs where
the innermost :func:`cluster` block says; an explicit ``client`` / ``scheduler`` / ``workers``
argument to :func:`map_units` wins over the block.

Each unit's seed comes from the study seed and the unit's key only (:func:`unit_seed`), or is
part of the unit itself, never from the order or place it runs in: results are identical
whatever the number of workers or their order. A worker that dies mid-run loses nothing: the
scheduler reruns its units on another worker (Dask's ``allowed-failures``), and since a unit is
a pure function of its input and seed, the rerun gives the same result (tested by killing a
worker process).

Dask is an optional dependency (``pip install 'pmirl[dask]'``).
"""

from __future__ import annotations

import logging
import warnings
import zlib
from collections.abc import Callable, Hashable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from pmirl._threads import single_threaded_blas
from pmirl.features import Demonstrations
from pmirl.fitting import FitResult, fit
from pmirl.fitting.pool import thread_map, usable_cores
from pmirl.model import ModularModel
from pmirl.objective import Objective

T = TypeVar("T")


def unit_seed(seed: int, key: Hashable) -> int:
    """The seed of one work unit: a function of the study ``seed`` and the unit's ``key``.

    ``key`` is hashed by its ``repr`` with CRC-32 (Python's ``hash`` of a string changes from
    process to process), mixed with ``seed`` by NumPy's ``SeedSequence``.
    """
    digest = zlib.crc32(repr(key).encode())
    return int(np.random.SeedSequence([int(seed), digest]).generate_state(1)[0])


def _distributed():
    try:
        import distributed
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(
            "running on a Dask cluster needs dask.distributed: pip install 'pmirl[dask]'"
        ) from err
    return distributed


def default_workers() -> int:
    """The local cluster's default size: the cores this process may use."""
    return usable_cores()


@contextmanager
def dask_client(
    client: Any = None, scheduler: str | None = None, workers: int | None = None
) -> Iterator[Any]:
    """A ``distributed.Client``: ``client`` as given, one connected to ``scheduler``, or one on
    a new local cluster of ``workers`` single-threaded processes (closed on exit)."""
    if client is not None:
        yield client
        return
    distributed = _distributed()
    if scheduler is not None:
        with distributed.Client(scheduler) as connected:
            yield connected
        return
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    with (
        distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,  # no heartbeat tracebacks when it shuts down
        ) as cluster,
        distributed.Client(cluster) as local,
    ):
        yield local


_ACTIVE: ContextVar[Any] = ContextVar("pmirl_parallel_client", default=None)
"""The ``distributed.Client`` of the innermost :func:`cluster` block (None: in this process)."""


@contextmanager
def cluster(
    client: Any = None, scheduler: str | None = None, workers: int | None = None
) -> Iterator[Any]:
    """Run every :func:`map_units` of the block (without cluster arguments of its own) on a
    Dask cluster: ``client``, the scheduler at ``scheduler``, or a new local cluster of
    ``workers`` processes (started once for the block, closed on exit).

    With none of the three, or ``workers=1``, the block runs in this process (the default:
    the same as no block). Yields the client (None in this process).
    """
    if client is None and scheduler is None and workers in (None, 1):
        token = _ACTIVE.set(None)
        try:
            yield None
        finally:
            _ACTIVE.reset(token)
        return
    with dask_client(client, scheduler, workers) as dask:
        token = _ACTIVE.set(dask)
        try:
            yield dask
        finally:
            _ACTIVE.reset(token)


def active_client() -> Any:
    """The client of the innermost :func:`cluster` block, or None (units run in this process)."""
    return _ACTIVE.get()


def no_progress(*_args, **_kwargs) -> None:
    """A progress callback that shows nothing."""
    return None


@single_threaded_blas
def map_units(
    fn: Callable[[Any, int], T],
    units: Mapping[Hashable, Any],
    seed: int = 0,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    advance: Callable[..., None] | None = None,
    steps: Mapping[Hashable, int] | None = None,
    threads: int | None = 1,
    processes: int = 1,
    costs: Mapping[Hashable, float] | None = None,
) -> dict[Hashable, T]:
    """``{key: fn(unit, unit_seed(seed, key))}`` for every unit, in the units' order.

    Args:
        fn: a picklable function of a unit and its seed (module-level, so workers import it).
        units: the work, by a key that names it (e.g. ``("subj25", "task 2", "fold 3")``).
        seed: the study seed.
        client: a ``distributed.Client`` to use (it stays open).
        scheduler: address of a running Dask scheduler (e.g. ``"tcp://10.0.0.1:8786"``).
        workers: size of a local cluster started for this call (``workers=1``: in this
            process).
        advance: a progress callback (``advance(n=1)``): called once per finished unit.
        steps: with ``advance``, the progress steps of each unit (by key): in this process
            ``fn(unit, seed, advance)`` advances the bar itself (from the unit's thread); on a
            cluster, ``advance(n)`` with the unit's steps when it finishes.
        threads: in this process, the units run on this many threads
            (:func:`pmirl.fitting.pool.thread_map`; None: ``PMIRL_THREADS``, else the cores);
            1, the default: one after another. Only for units that may share a process
            (:func:`pmirl.fitting.pool.thread_safe`); on a cluster it is not used. Without
            ``steps``, ``advance()`` is called from the calling thread as each unit finishes.
        processes: in this process, split the units over this many processes: this one and
            ``processes - 1`` started for the call (:func:`pmirl._spawn.spawned`), each running
            its share on ``threads`` threads. Threads of one process take turns on its
            interpreter lock (the optimizers' Python between XLA calls); processes do not, but
            each costs a start (~2 s: importing pmirl and JAX) and pickles its units. A
            started process's units advance the bar as they finish, as here.
        costs: with ``processes``, the units' relative costs (by key; default equal): the
            shares are balanced by them (largest first, to the least loaded process).

    With none of ``client``, ``scheduler``, ``workers``: the cluster of the innermost
    :func:`cluster` block, else this process. A caller that runs its units on a cluster
    inside a :func:`cluster` block and in threads otherwise passes ``threads=None``.
    """
    keys = list(units)
    seeds = [unit_seed(seed, k) for k in keys]
    advance = advance or no_progress
    if client is None and scheduler is None and workers is None:
        client = active_client()
        if client is None:
            workers = 1
    if client is None and scheduler is None and workers == 1:
        items = [(units[k], s) for k, s in zip(keys, seeds, strict=True)]
        unit_steps = [1 if steps is None else steps[k] for k in keys]
        weights = [1.0 if costs is None else float(costs[k]) for k in keys]
        done = _in_processes(fn, items, unit_steps, weights, processes, threads, advance, steps)
        return dict(zip(keys, done, strict=True))
    with dask_client(client, scheduler, workers) as dask:
        futures = dask.map(fn, [units[k] for k in keys], seeds, pure=False)
        key_of = {f.key: k for f, k in zip(futures, keys, strict=True)}
        for done in _distributed().as_completed(futures):
            advance(1 if steps is None else steps[key_of[done.key]])
        results = dask.gather(futures)
    return dict(zip(keys, results, strict=True))


def shares(costs: list[float], n: int) -> list[list[int]]:
    """Indices of ``costs`` in ``n`` shares of about equal total cost: largest first, each to
    the least loaded share (ties: the first); each share in its indices' order."""
    if n < 1:
        raise ValueError(f"processes must be >= 1, got {n}")
    load, out = [0.0] * n, [[] for _ in range(n)]
    for i in sorted(range(len(costs)), key=lambda i: (-costs[i], i)):
        j = load.index(min(load))
        out[j].append(i)
        load[j] += costs[i]
    return [sorted(share) for share in out if share]


@single_threaded_blas
def unit_share(
    fn: Callable,
    items: list[tuple],
    threads: int | None,
    with_steps: bool,
    advance: Callable[..., None] | None = None,
) -> list:
    """``[fn(unit, seed) for unit, seed in items]`` on ``threads`` threads: one share of
    :func:`map_units`, here or in a started process. ``with_steps``: ``fn`` reports its own
    steps (``fn(unit, seed, advance)``), else ``advance()`` once per unit; ``advance``
    defaults to :func:`pmirl._spawn.report_progress` (to the caller of a started process)."""
    if advance is None:
        from pmirl._spawn import report_progress as advance
    if with_steps:
        return thread_map(lambda item: fn(item[0], item[1], advance), items, threads)
    return thread_map(lambda item: fn(*item), items, threads, advance)


def _in_processes(fn, items, unit_steps, costs, processes, threads, advance, steps) -> list:
    """:func:`map_units` in this process and ``processes - 1`` started ones (:func:`shares`);
    results in the items' order. A started share's progress reaches ``advance`` as it goes."""
    from pmirl._spawn import SpawnError, spawned

    groups = shares(costs, min(int(processes), max(len(items), 1))) if items else [[]]
    with_steps = steps is not None
    started = []
    for group in groups[1:]:
        reported = [0]  # what the share's process reported, for a share run here after all

        def progress(n: int, reported=reported) -> None:
            reported[0] += n
            advance(n)

        share = [items[i] for i in group]
        future = spawned(unit_share, fn, share, threads, with_steps, progress=progress)
        started.append((group, future, reported))
    results: list = [None] * len(items)
    here = groups[0]
    done = unit_share(fn, [items[i] for i in here], threads, with_steps, advance)
    for i, result in zip(here, done, strict=True):
        results[i] = result
    for group, future, reported in started:
        try:
            done = future.result()
        except SpawnError as error:  # the process died: its share runs here
            warnings.warn(f"{error}; running its {len(group)} units here", stacklevel=3)
            done = unit_share(fn, [items[i] for i in group], threads, with_steps, no_progress)
            advance(max(0, sum(unit_steps[i] for i in group) - reported[0]))
        for i, result in zip(group, done, strict=True):
            results[i] = result
    return results


@dataclass(frozen=True)
class FitJob:
    """One fit as a work unit (for :func:`map_units` with :func:`run_fit_job`).

    Attributes:
        model, demos: what to fit to what.
        method: ``"cmaes"`` or ``"lbfgs"`` (:func:`pmirl.fitting.fit`).
        l1: L1 weight (eq. 2.7).
        weights: per-decision weights (0 leaves a decision out: a cross-validation fold).
        likelihood: ``"honest"`` or ``"thesis"``.
        options: optimizer options.
    """

    model: ModularModel
    demos: Demonstrations
    method: str = "cmaes"
    l1: float = 0.0
    weights: np.ndarray | None = None
    likelihood: str = "honest"
    options: Mapping[str, Any] = field(default_factory=dict)


def run_fit_job(job: FitJob, seed: int) -> FitResult:
    """Run one :class:`FitJob` with the optimizer seeded by ``seed``."""
    objective = Objective(
        job.model, job.demos, l1=job.l1, weights=job.weights, likelihood=job.likelihood
    )
    return fit(
        job.model,
        job.demos,
        method=job.method,
        l1=job.l1,
        random_state=seed,
        objective=objective,
        **dict(job.options),
    )
