"""Random objective problems shared by the objective's tests."""

import numpy as np

from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module

NAMES = ("t", "o", "p")


def random_problem(
    rng,
    n,
    objects=("nearest", "nearest", "sum"),
    radius=("o",),
    low_discount=0.0,
    absent=0.3,
    per_module=(1, 3, 2),
    a=5,
):
    """Features of ``n`` decisions (absent objects' distances NaN: any value is allowed there),
    demonstrations and a model of the modules :data:`NAMES` (``radius``: those with a fitted
    radius; discounts in ``[low_discount, 1]``; eta estimated)."""
    module_of = np.repeat(np.arange(3), per_module)
    present = rng.random((n, module_of.size)) >= absent
    distance = rng.uniform(0, 4, (n, a, module_of.size))
    distance[~np.broadcast_to(present[:, None, :], distance.shape)] = np.nan
    demos = Demonstrations(Features(distance, present, module_of, NAMES), rng.integers(0, a, n))
    model = ModularModel(
        tuple(
            Module(
                nm,
                discount_bounds=(low_discount, 1.0),
                objects=o,
                radius_bounds=(0, 2) if nm in radius else None,
            )
            for nm, o in zip(NAMES, objects, strict=True)
        ),
        estimate_eta=True,
        eta_max=10.0,
    )
    return demos, model
