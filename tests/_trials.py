"""Shared test helper: two lists of trials hold the same samples and scenes."""

import numpy as np

from pmirl.data.trial import ARRAY_FIELDS, Trial

FIELDS = ARRAY_FIELDS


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


def random_trial(subject: str, number: int, n: int, rng, float_t: bool = False) -> Trial:
    """A trial with random samples and scene exercising every field of the table format:
    heading and radii on odd trial numbers, an end point unless the number is a multiple of 3,
    removals at every row including 0 (gone before the first) and ``n`` (after the last)."""
    t = np.cumsum(rng.uniform(0.1, 0.3, n)) if float_t else np.arange(n) + 5
    path = rng.normal(0, 1, size=(6, 2))
    return Trial(
        subject=subject,
        trial=number,
        task=int(rng.integers(1, 5)),
        t=t,
        position=rng.normal(0, 1, size=(n, 2)),
        heading_deg=rng.uniform(0, 360, n) if number % 2 else None,
        targets=rng.normal(0, 1, size=(7, 2)),
        target_removed_at=rng.integers(-1, n + 1, size=7),
        obstacles=rng.normal(0, 1, size=(4, 2)),
        obstacle_removed_at=rng.integers(-1, n + 1, size=4),
        path=path,
        end=path[-1] if number % 3 else None,
        target_radius=rng.uniform(0.1, 0.4, 7) if number % 2 else None,
    )
