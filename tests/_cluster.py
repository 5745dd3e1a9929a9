"""Tests' Dask helpers: a real two-worker cluster in this process, and results without times."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pytest


@contextmanager
def local_cluster() -> Iterator:
    """A real ``distributed.LocalCluster`` of two single-threaded workers (skips without Dask)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        yield cluster


@contextmanager
def on_local_cluster() -> Iterator:
    """:func:`local_cluster` as the enclosing ``pmirl.parallel.cluster`` block (its client)."""
    from pmirl import parallel

    with local_cluster() as local, parallel.cluster(scheduler=local.scheduler_address) as client:
        yield client


def untimed(tree):
    """``tree`` without its wall-clock times (the only thing allowed to differ)."""
    if isinstance(tree, dict):
        return {k: untimed(v) for k, v in tree.items() if "time" not in k}
    if isinstance(tree, list):
        return [untimed(v) for v in tree]
    return tree
