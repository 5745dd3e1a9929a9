"""Log likelihood of per-subject parameters: total (for NUTS), per decision and per trial.

:func:`subject_objectives` / :func:`total_log_likelihood` give the density NUTS samples: one
:class:`pmirl.objective.Objective` per subject, padded to its own size, the data of the
subjects of one size stacked and :func:`pmirl.objective.pure_objective` (the package's fast,
specialised eq. 2.5) vmapped over them. The pointwise functions below serve the per-trial
log likelihood of model comparison.

Built from the objective's public pieces, not a second implementation: each subject's ``theta``
is unpacked by :meth:`pmirl.model.ModularModel.unpack` (and
:meth:`~pmirl.model.ModularModel.rule_parameters`), the global Q of each decision is
:func:`pmirl.model.q_with_rule` (thesis eq. 2.1, 2.2; the model's combination rule of
:mod:`pmirl.arbitration`, the sum by default) with the parameters of the decision's subject,
and the log probability of the chosen action is
:func:`pmirl.objective.softmax_log_likelihood` (eq. 2.3, 2.5). Everything is a pure JAX function
of ``thetas [S, D]``: jit-able, differentiable (NUTS) and vmap-able over posterior draws.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.model import ModularModel, q_with_rule
from pmirl.objective import Objective, padded_size, pure_objective, softmax_log_likelihood
from pmirl.population.data import PopulationData


class SubjectObjectives(NamedTuple):
    """Per-subject objective data, stacked on a leading subject axis in buckets of subjects of
    one padded size (jit arguments).

    Each bucket's ``distance`` is the objective's data layout: ``[S_b, C, K, A, B]`` for the
    sum rule, the tuple ``(distance [S_b, N, A, K], present [S_b, N, K], module_of [S_b, K],
    actions [S_b, N])`` for the other combination rules
    (:func:`pmirl.arbitration.padded_rule_data`); ``subjects`` holds the bucket's subjects
    (indices into the rows of ``thetas``). Padding every subject to the largest one's size
    cost the 22-subject study's NUTS 1.5 times the work (one subject of 1,016 decisions, the
    others 491 to 739).
    """

    distance: tuple
    weights: tuple  # per bucket [S_b, C, B] ([S_b, N] for a combination rule)
    subjects: tuple  # per bucket [S_b] int


BUCKET_OVERHEAD = 2048
"""Padded decisions a bucket of its own must save to be worth its own vmapped call: on this
machine a call cost ~0.19 ms against ~0.15 us a decision (the 2-chain float32 gradient, 3
and 22 subjects, 2026-12-16; per-size buckets made the built-in demo's 3-subject gradient
1.8 times slower)."""


def size_buckets(sizes: list[int], overhead: int | None = None) -> list[tuple[int, list]]:
    """The subjects (indices of ``sizes``, their own padded sizes) grouped by the size they
    are padded to: one group per size, then neighbouring groups merged (the smaller padded
    to the larger) while a merge adds less than ``overhead`` (default
    :data:`BUCKET_OVERHEAD`) padded decisions."""
    overhead = BUCKET_OVERHEAD if overhead is None else overhead
    groups = [(size, [s for s, z in enumerate(sizes) if z == size]) for size in sorted(set(sizes))]
    while len(groups) > 1:
        costs = [
            len(groups[i][1]) * (groups[i + 1][0] - groups[i][0]) for i in range(len(groups) - 1)
        ]
        i = int(np.argmin(costs))
        if costs[i] >= overhead:
            break
        groups[i : i + 2] = [(groups[i + 1][0], sorted(groups[i][1] + groups[i + 1][1]))]
    return groups


def subject_objectives(
    model: ModularModel,
    data: PopulationData,
    weights: np.ndarray | None = None,
    dtype: str = "float64",
) -> tuple[object, SubjectObjectives]:
    """The shared static spec and the stacked data of one :class:`Objective` per subject,
    each padded to :func:`pmirl.objective.padded_size` of its own decisions and stacked with
    the subjects of that size.

    Args:
        model: the modular model.
        data: the population data.
        weights: ``[N]`` per-decision weights (default 1).
        dtype: the features' type in the objective (``"float32"`` computes the decays in
            float32, Q and all sums stay float64; :class:`pmirl.objective.Objective`).

    Raises:
        ValueError: a subject has no decision of positive weight, or the subjects' objectives
            are specialised differently (then the model cannot share one compiled density).
    """
    w = np.ones(len(data)) if weights is None else np.asarray(weights, dtype=np.float64)
    masks = [data.subject_index == s for s in range(data.n_subjects)]
    groups = size_buckets([padded_size(int(m.sum())) for m in masks])
    sizes = {s: size for size, members in groups for s in members}
    objectives = []
    for s, mask in enumerate(masks):
        if not w[mask].sum() > 0:
            raise ValueError(f"subject {data.subjects[s]} has no decision left to fit")
        objectives.append(
            Objective(model, data.demos.subset(mask), weights=w[mask], pad_to=sizes[s], dtype=dtype)
        )
    spec = objectives[0].spec
    if any(o.spec != spec for o in objectives):
        raise ValueError("the subjects' objectives differ in layout; cannot stack them")

    def stack(*parts):
        return jnp.stack(parts)

    buckets = [members for _, members in groups]
    return spec, SubjectObjectives(
        tuple(jax.tree_util.tree_map(stack, *[objectives[s].data[0] for s in b]) for b in buckets),
        tuple(jnp.stack([objectives[s].data[1] for s in b]) for b in buckets),
        tuple(jnp.asarray(b, dtype=jnp.int32) for b in buckets),
    )


def total_log_likelihood(spec, thetas, stacked: SubjectObjectives):
    """Sum over subjects of the weighted eq. 2.5 log likelihood of ``thetas [S, D]``."""
    one = jax.vmap(lambda th, d, w: pure_objective(spec, th, d, w, 0.0)[0])
    parts = zip(stacked.distance, stacked.weights, stacked.subjects, strict=True)
    return sum(jnp.sum(one(thetas[index], d, w)) for d, w, index in parts)


class Arrays(NamedTuple):
    """The data of a population, prepared for one model, as JAX arrays."""

    distance: jnp.ndarray  # [N, A, K]
    present: jnp.ndarray  # [N, K]
    module_of: jnp.ndarray  # [K]
    actions: jnp.ndarray  # [N]
    subject_index: jnp.ndarray  # [N]
    trial_index: jnp.ndarray  # [N]


def prepare(model: ModularModel, data: PopulationData) -> Arrays:
    """Align the features with ``model`` (:meth:`ModularModel.prepare`) and move them to JAX."""
    f = model.prepare(data.demos.features)
    return Arrays(
        jnp.asarray(f.distance),
        jnp.asarray(f.present),
        jnp.asarray(f.module_of),
        jnp.asarray(data.demos.actions),
        jnp.asarray(data.subject_index),
        jnp.asarray(data.trial_index),
    )


def module_parameters(model: ModularModel, thetas):
    """Per-subject ``rewards, discounts, radii`` (``[S, M]`` each), the combination rule's
    parameters ``[S, R]`` (``R = 0`` for the sum) and eta."""
    rewards, discounts, radii = jax.vmap(lambda th: model.unpack(th)[:3])(thetas)
    return rewards, discounts, radii, model.rule_parameters(thetas), model.unpack(thetas[0])[3]


def decision_log_likelihood(model: ModularModel, thetas, arrays: Arrays):
    """``[N]`` log probability of each observed action under its subject's ``theta`` (eq. 2.5).

    Args:
        model: the modular model.
        thetas: ``[S, D]`` parameter vectors, one per subject.
        arrays: :func:`prepare` output.
    """
    rewards, discounts, radii, extra, eta = module_parameters(model, thetas)
    s = arrays.subject_index

    def one(r, g, rad, e, d, p):
        return q_with_rule(model.rule, e, r, g, rad, d[None], p[None], arrays.module_of)[0]

    q = jax.vmap(one)(rewards[s], discounts[s], radii[s], extra[s], arrays.distance, arrays.present)
    return softmax_log_likelihood(q, arrays.actions, eta)


def trial_log_likelihood(model: ModularModel, thetas, arrays: Arrays, n_trials: int):
    """``[T]`` log likelihood of each trial: the sum over its decisions (the LOO unit)."""
    ll = decision_log_likelihood(model, thetas, arrays)
    return jax.ops.segment_sum(ll, arrays.trial_index, num_segments=n_trials)


def trial_log_likelihood_draws(
    model: ModularModel, thetas: np.ndarray, arrays: Arrays, n_trials: int, batch: int = 4
) -> np.ndarray:
    """``[..., T]`` per-trial log likelihood of many draws ``thetas [..., S, D]``.

    Evaluated in batches of ``batch`` draws (one compilation, bounded memory). Small batches
    keep each batch's ``[batch, N, A, K]`` temporaries in the cache: 200 draws of a 22-subject
    task (13,755 decisions) took 0.7 to 1.0 s in batches of 1 to 8 against 1.8 s in batches of
    256 (one core, 2026-12-17).
    """
    thetas = np.asarray(thetas, dtype=np.float64)
    lead = thetas.shape[:-2]
    flat = thetas.reshape((-1,) + thetas.shape[-2:])
    fn = _draws_function(model, n_trials)
    out = []
    for start in range(0, flat.shape[0], batch):
        chunk = flat[start : start + batch]
        pad = batch - chunk.shape[0]
        padded = np.concatenate([chunk, np.repeat(chunk[-1:], pad, axis=0)]) if pad else chunk
        out.append(np.asarray(fn(jnp.asarray(padded), arrays))[: chunk.shape[0]])
    return np.concatenate(out).reshape(lead + (n_trials,))


_DRAW_FUNCTIONS: dict = {}


def _draws_function(model: ModularModel, n_trials: int):
    key = (model, n_trials)
    if key not in _DRAW_FUNCTIONS:
        _DRAW_FUNCTIONS[key] = jax.jit(
            jax.vmap(lambda th, arr: trial_log_likelihood(model, th, arr, n_trials), (0, None))
        )
    return _DRAW_FUNCTIONS[key]
