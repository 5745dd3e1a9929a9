"""Objectives of one model on several data sets, stacked for the batched optimizers.

:mod:`pmirl.fitting.batched` (L-BFGS) and :mod:`pmirl.fitting.batched_cmaes` (CMA-ES) compile
one program for a stack of problems: the objectives must share the model, the likelihood
convention and the specialisation (:attr:`pmirl.objective.Objective.spec`) and have data of one
padded shape (:func:`batch_objectives` pads them so).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pmirl._jax import jnp
from pmirl.features import Demonstrations
from pmirl.model import ModularModel
from pmirl.objective import Objective, padded_size


def stack_objectives(objectives: Sequence[Objective]):
    """The shared spec and the objectives' data stacked on a new leading axis."""
    if not objectives:
        raise ValueError("a batch needs at least one objective")
    spec = objectives[0].spec
    if spec.model.rule.name != "sum":
        raise ValueError(
            f"batched fits take the sum rule only, not '{spec.model.rule.name}': "
            "fit combination-rule models one at a time with pmirl.fit"
        )
    shape = objectives[0].data[0].shape
    for i, obj in enumerate(objectives):
        if obj.spec != spec:
            raise ValueError(
                f"objective {i} has another model, likelihood or layout than objective 0: "
                "a batch is one model on data of one shape"
            )
        if obj.data[0].shape != shape or obj.data[0].dtype != objectives[0].data[0].dtype:
            raise ValueError(
                f"objective {i} has data of shape {obj.data[0].shape}, objective 0 {shape}: "
                "build them with one pad_to (see batch_objectives)"
            )
    distance = jnp.stack([o.data[0] for o in objectives])
    weights = jnp.stack([o.data[1] for o in objectives])
    l1 = jnp.asarray([o.l1 for o in objectives])
    return spec, (distance, weights, l1)


def seeds_for(random_state: int | Sequence[int], n: int) -> list[int]:
    if isinstance(random_state, int | np.integer):
        return [int(random_state)] * n
    seeds = [int(s) for s in random_state]
    if len(seeds) != n:
        raise ValueError(f"random_state has {len(seeds)} seeds for {n} objectives")
    return seeds


def batch_objectives(
    model: ModularModel,
    demos: Sequence[Demonstrations],
    weights: Sequence[np.ndarray | None] | None = None,
    l1: float | Sequence[float] = 0.0,
    likelihood: str = "honest",
    dtype: str = "float64",
) -> list[Objective]:
    """Objectives of one model on several data sets, padded to one shape (one compilation).

    ``fit_batched(batch_objectives(model, demos, ...), **options)`` (or
    :func:`pmirl.fitting.batched_cmaes.fit_cmaes_batched`) fits them all at once.
    """
    demos = list(demos)
    weights = [None] * len(demos) if weights is None else list(weights)
    l1s = [float(l1)] * len(demos) if np.isscalar(l1) else [float(v) for v in l1]
    if not len(weights) == len(l1s) == len(demos):
        raise ValueError(
            f"{len(demos)} data sets, {len(weights)} weight vectors, {len(l1s)} L1 weights"
        )
    size = padded_size(max((len(d) for d in demos), default=0))
    return [
        Objective(model, d, l1=lam, weights=w, pad_to=size, likelihood=likelihood, dtype=dtype)
        for d, w, lam in zip(demos, weights, l1s, strict=True)
    ]
