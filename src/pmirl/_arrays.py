"""Small helpers for classes that hold arrays."""

from __future__ import annotations

import numpy as np


def axis_length(array: str, axis: int, doc: str) -> property:
    """A read-only property: the length of axis ``axis`` of the attribute ``array``.

    ``n_actions = axis_length("distance", 1, "A: actions per decision.")`` in a class body
    reads ``self.distance.shape[1]``.
    """
    return property(lambda self: getattr(self, array).shape[axis], doc=doc)


ALIGNMENT = 64
"""Bytes: XLA on the CPU reads a NumPy array in place (``jax.dlpack.from_dlpack``, no copy)
only when its data start at a multiple of 64; NumPy's own large arrays start 16 bytes into a
page (glibc's ``mmap`` header), so JAX would copy them."""


def empty_aligned(shape, dtype, alignment: int = ALIGNMENT) -> np.ndarray:
    """An uninitialised C-contiguous array whose data start at a multiple of ``alignment``
    bytes (a view into a slightly larger buffer, which it keeps alive)."""
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    buffer = np.empty(nbytes + alignment, dtype=np.uint8)
    start = -buffer.ctypes.data % alignment
    return buffer[start : start + nbytes].view(dtype).reshape(shape)


def aligned(array: np.ndarray, alignment: int = ALIGNMENT) -> np.ndarray:
    """``array`` if it is C-contiguous and starts at a multiple of ``alignment`` bytes, else a
    C-contiguous copy that does (:func:`empty_aligned`)."""
    if array.flags.c_contiguous and array.ctypes.data % alignment == 0:
        return array
    out = empty_aligned(array.shape, array.dtype, alignment)
    out[...] = array
    return out
