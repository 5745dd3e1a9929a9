"""The objective's data layout: the features re-laid out once, for a fast likelihood.

The softmax log likelihood (thesis eq. 2.5) does not change when the actions of a decision are
permuted, nor when a constant is added to all of a decision's Q values. The layout uses both:

- the chosen action is swapped to action 0, so the numerator is ``z[0]`` (no gather);
- an absent object (a collected target, a module with fewer instances at this decision) gets
  distance 0 at every action: its term ``r * gamma ** 0`` is the same for all actions and
  cancels in eq. 2.5, so no presence mask is needed;
- "nearest" modules are reduced to their nearest present object (``Features.nearest``);
- distances are stored ``[C, K, A, B]``: C chunks of B decisions, the K module instances
  grouped by module (so each module is a static slice, no gather), decisions innermost (the
  vectorised axis). The chunks bound the memory of a gradient to that of one chunk.

Only the likelihood may use this layout: Q values themselves are not those of eq. 2.1 (use
:meth:`pmirl.model.ModularModel.q_values`).

The layout is a second copy of the distances, as large as the features in float64. The other
layout, ``"shared"`` (:func:`shared`), is no copy: the objective reads the features' own
``[N, A, K]`` array in place (on the CPU; 64-byte aligned, as :class:`pmirl.features.Features`
stores large arrays), with the presence mask, the chosen action gathered and each module's
objects as static columns ("nearest" modules of several objects reduced once, a fraction of
the features). It holds the features once, at some cost in the speed of values
(docs/speed.md); :func:`choose` picks it where the copy would not fit in memory.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel

DTYPES = ("float64", "float32")
LAYOUTS = ("auto", "copy", "shared")
"""``"copy"``: the re-laid-out copy (:func:`encode`); ``"shared"``: the features read in place
(:func:`shared`); ``"auto"``: :func:`choose`."""
SHARED_MEMORY_SHARE = 0.25
"""``"auto"`` shares the features when the copy would take more than this share of the memory
the system says is available (``MemAvailable``)."""
SHARED_MIN_BYTES = 1 << 26
"""``"auto"`` never shares a copy smaller than this (64 MiB): it costs little memory, and
objectives this small are built by the thousand (folds, subjects), each without a look at the
system's memory."""
CHUNK = 16_384
"""Largest chunk of decisions (a power of two; 16384 x 7 actions x 8 bytes = 0.9 MB a module)."""


class Segment(NamedTuple):
    """The instances ``[start, stop)`` of one module and what its compiled term needs.

    Attributes:
        start, stop: the module's rows of the K axis.
        radius: the module's radius may be non-zero (fitted, or fixed above 0).
        zero_discount: the module's discount may be 0 (the ``0 ** 0`` branch is needed).
    """

    start: int
    stop: int
    radius: bool
    zero_discount: bool


def _columns(model: ModularModel, features: Features) -> list[np.ndarray | None]:
    """Per module: its feature columns ("sum"), or None for "nearest" (one reduced column)."""
    index = {name: i for i, name in enumerate(features.module_names)}
    missing = [m.name for m in model.modules if m.name not in index]
    if missing:
        raise ValueError(
            f"unknown module name(s) {missing}: the features have {features.module_names}"
        )
    return [
        None if m.objects == "nearest" else np.flatnonzero(features.module_of == index[m.name])
        for m in model.modules
    ]


def segments(model: ModularModel, features: Features) -> tuple[Segment, ...]:
    """The static layout of ``model`` on ``features`` (instances per module, needed branches)."""
    out, start = [], 0
    for module, cols in zip(model.modules, _columns(model, features), strict=True):
        width = 1 if cols is None else cols.size
        radius = module.radius_bounds is not None or module.radius > 0
        if module.fixed_discount is not None:
            zero = module.fixed_discount == 0
        else:
            zero = module.discount_bounds[0] <= 0
        out.append(Segment(start, start + width, bool(radius), bool(zero)))
        start += width
    return tuple(out)


def chunking(size: int) -> tuple[int, int]:
    """``(C, B)``: chunks and decisions per chunk for ``size`` decisions (``C * B >= size``).

    One chunk up to :data:`CHUNK`; beyond, the largest power of two dividing ``size`` (at most
    :data:`CHUNK`, at least 1024, else ``size`` is rounded up to a multiple of :data:`CHUNK`).
    """
    if size <= CHUNK:
        return 1, size
    block = min(size & -size, CHUNK)
    if block < 1024:
        block = CHUNK
    return -(-size // block), block


def _module_block(features: Features, name_index: int, cols, rows: slice) -> np.ndarray:
    """``[k, n, A]`` distances of one module on ``rows``, absent objects at 0."""
    distance = features.distance[rows]
    present = features.present[rows]
    if cols is None:  # nearest present instance
        cols = np.flatnonzero(features.module_of == name_index)
        if cols.size == 0:
            return np.zeros((1,) + distance.shape[:2])
        d = np.where(present[:, None, cols], distance[:, :, cols], np.inf).min(axis=2)
        d[~present[:, cols].any(axis=1)] = 0.0
        return d[None]
    d = np.moveaxis(distance[:, :, cols], 2, 0).copy()
    d[np.broadcast_to(~present[:, cols].T[:, :, None], d.shape)] = 0.0
    return d


def _chunk(model, demos: Demonstrations, columns, rows: slice, block: int, dtype) -> np.ndarray:
    """The ``[K, A, block]`` layout of decisions ``rows`` (zero-padded to ``block``)."""
    f = demos.features
    index = {name: i for i, name in enumerate(f.module_names)}
    parts = [
        _module_block(f, index[m.name], cols, rows)
        for m, cols in zip(model.modules, columns, strict=True)
    ]
    d = np.concatenate(parts, axis=0)  # [K, n, A]
    actions = demos.actions[rows]
    n = actions.size
    at = np.arange(n)
    chosen = d[:, at, actions].copy()
    d[:, at, actions] = d[:, at, 0]
    d[:, :, 0] = chosen
    out = np.zeros((d.shape[0], d.shape[2], block), dtype=dtype)
    out[:, :, :n] = np.swapaxes(d, 1, 2)
    return out


@partial(jax.jit, donate_argnums=0)
def _put(buffer, chunk, c):
    return jax.lax.dynamic_update_index_in_dim(buffer, chunk, c, 0)


def encode(
    model: ModularModel, demos: Demonstrations, weights: np.ndarray, size: int, dtype: str
) -> tuple[jax.Array, jax.Array]:
    """Distances ``[C, K, A, B]`` (``dtype``) and weights ``[C, B]`` (float64) on the device.

    Built one chunk at a time into a donated device buffer: the peak memory is the features plus
    the layout plus one chunk (no full-size temporary).
    """
    n = len(demos)
    n_chunks, block = chunking(size)
    columns = _columns(model, demos.features)
    k = segments(model, demos.features)[-1].stop
    w = np.zeros(n_chunks * block)
    w[:n] = weights
    buffer = jnp.zeros((n_chunks, k, demos.features.n_actions, block), dtype=dtype)
    for c in range(n_chunks):
        rows = slice(min(c * block, n), min((c + 1) * block, n))
        buffer = _put(buffer, _chunk(model, demos, columns, rows, block, dtype), c)
    return buffer, jnp.asarray(w.reshape(n_chunks, block))


def module_columns(model: ModularModel, features: Features) -> tuple[tuple[int, ...] | None, ...]:
    """Per module of ``model``: the columns of ``features`` (objects) it reads in place, or None
    for a "nearest" module of several objects (its nearest object is reduced once,
    :func:`shared`)."""
    out = []
    for m, cols in zip(model.modules, _columns(model, features), strict=True):
        if cols is None:  # "nearest": its one object is read in place, several are reduced
            cols = np.flatnonzero(features.module_of == features.module_names.index(m.name))
            if cols.size > 1:
                out.append(None)
                continue
        out.append(tuple(int(k) for k in cols))
    return tuple(out)


def unshareable(model: ModularModel, n: int, size: int, dtype: str) -> str | None:
    """Why the features of ``n`` decisions cannot be read in place, or None if they can."""
    if model.rule.name != "sum":
        return f"the combination rule {model.rule.name!r} has a layout of its own"
    if dtype != "float64":
        return f"the features are float64, the objective's dtype is {dtype}"
    if size != n:
        return f"padding {n} decisions to {size} needs a copy"
    return None


def available_memory() -> int | None:
    """Bytes of memory the system says are available (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def choose(layout: str, reason: str | None, copy_bytes: int) -> str:
    """The layout to use: ``"copy"`` or ``"shared"`` (``reason``: :func:`unshareable`).

    ``"auto"`` shares the features when they can be shared, the computation runs on the CPU
    (elsewhere the copy is on the device), the copy is at least :data:`SHARED_MIN_BYTES` and
    it would take more than :data:`SHARED_MEMORY_SHARE` of :func:`available_memory` (unknown:
    the copy).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout == "shared" and reason is not None:
        raise ValueError(f"layout='shared' is not possible here: {reason}")
    if layout != "auto":
        return layout
    if reason is not None or copy_bytes < SHARED_MIN_BYTES or jax.default_backend() != "cpu":
        return "copy"
    available = available_memory()
    short = available is not None and copy_bytes > SHARED_MEMORY_SHARE * available
    return "shared" if short else "copy"


def shared(
    model: ModularModel, demos: Demonstrations, weights: np.ndarray
) -> tuple[tuple, jax.Array]:
    """``(distance [N, A, K], present [N, K], actions [N], nearest)`` and weights ``[N]`` on the
    device; ``nearest``: per module of :func:`module_columns` None, its nearest object's
    distances ``[N, A]`` (absent at 0, as in :func:`encode`), reduced here once.

    On the CPU the distances are the features' own memory (``jax.dlpack.from_dlpack``: no copy
    when the array is 64-byte aligned, as :class:`pmirl.features.Features` stores large ones);
    on an accelerator they are copied to it. The presence mask, actions, reduced modules and
    weights (a fraction of the distances' bytes) are copied.
    """
    f = demos.features
    try:  # a read-only array cannot be exported (DLPack): then a copy
        cpu = jax.default_backend() == "cpu"
        distance = jax.dlpack.from_dlpack(f.distance) if cpu else jnp.asarray(f.distance)
    except BufferError:
        distance = jnp.asarray(f.distance)
    nearest = []
    for m, cols in zip(model.modules, module_columns(model, f), strict=True):
        if cols is None:
            d = np.empty(f.distance.shape[:2])
            for start in range(0, len(d), CHUNK):  # in chunks: no full-size temporary
                rows = slice(start, start + CHUNK)
                d[rows] = _module_block(f, f.module_names.index(m.name), None, rows)[0]
            nearest.append(jnp.asarray(d))
    actions = jnp.asarray(demos.actions, dtype=jnp.int32)
    data = (distance, jnp.asarray(f.present), actions, tuple(nearest))
    return data, jnp.asarray(weights, dtype=jnp.float64)
