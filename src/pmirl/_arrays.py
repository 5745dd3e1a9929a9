"""Small helpers for classes that hold arrays."""

from __future__ import annotations


def axis_length(array: str, axis: int, doc: str) -> property:
    """A read-only property: the length of axis ``axis`` of the attribute ``array``.

    ``n_actions = axis_length("distance", 1, "A: actions per decision.")`` in a class body
    reads ``self.distance.shape[1]``.
    """
    return property(lambda self: getattr(self, array).shape[axis], doc=doc)
