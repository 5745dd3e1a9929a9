"""Shared test helper: two lists of trials hold the same samples and scenes."""

import numpy as np

from pmirl.data.trial import Trial

FIELDS = (
    "t",
    "position",
    "heading_deg",
    "targets",
    "target_removed_at",
    "obstacles",
    "obstacle_removed_at",
    "path",
    "end",
    "target_radius",
    "obstacle_radius",
)


def assert_same_trials(got: list[Trial], expected: list[Trial]) -> None:
    """Same (subject, trial, task) in the same order, and equal arrays field by field."""
    assert [(tr.subject, tr.trial, tr.task) for tr in got] == [
        (tr.subject, tr.trial, tr.task) for tr in expected
    ]
    for a, b in zip(got, expected, strict=True):
        for name in FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=f"{a.source}: {name}")
