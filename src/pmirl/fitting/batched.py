"""Many fits at once: one compiled, vectorised L-BFGS over a stack of problems.

A study is made of many small independent fits of one model on data of one shape
(cross-validation folds x module ablations x subjects x tasks, Table 4.1's layouts, recovery
replications). :func:`fit_batched` stacks their objectives (:class:`pmirl.objective.Objective`,
same model, convention and padded shape) and runs one jit-compiled L-BFGS (``optax.lbfgs`` with
its zoom line search, Nocedal & Wright's strong-Wolfe search) vectorised over problems and start
points, maximising eq. 2.7 (eq. 2.5 when ``l1 == 0``).

Bounds: each parameter is ``lo + (hi - lo) * sigmoid(z)`` with ``z`` unbounded. An optimum on a
bound is approached but never reached that way (and ever more slowly), so a second run holds
the parameters that ended near a bound, pushing out of the box, on it (and, with an L1 term,
the rewards near 0 that the subgradient condition puts at 0); every end point is then
*snapped*: entries
within ``1e-4`` of a bound (in the unit cube) are put on it, and rewards that close to 0 are
set to 0 (the L1 term of eq. 2.7 has its kink there); the best of the three points is kept.
The objective must be smooth elsewhere: the "thesis" likelihood convention (normalised rewards,
a kink wherever a reward is 0) is refused. The start points are those of the one-at-a-time
:func:`pmirl.fitting.fit_lbfgs` (same seeds), and the answers agree with it (log likelihood
within 1e-4 per fit, tested; at an L1 kink the batched fit may be the better one).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
import optax

from pmirl._jax import jax, jnp
from pmirl.features import Demonstrations
from pmirl.fitting.batched_cmaes import fit_cmaes_batched
from pmirl.fitting.lbfgs import objective_starts
from pmirl.fitting.result import FitResult
from pmirl.fitting.stack import batch_objectives, seeds_for, stack_objectives
from pmirl.model import ModularModel
from pmirl.objective import Objective, pure_objective

__all__ = ["batch_objectives", "can_batch", "fit_all", "fit_batched"]

EDGE = 1e-6
"""Start points are kept this far (unit cube) inside the bounds, where ``logit`` is finite."""
SNAP = 1e-4
"""End points this close (unit cube) to a bound are tried on the bound."""
HOLD = 0.05
"""After a first run, parameters this close (unit cube) to a bound, with the gradient pointing
out of the box, are held on the bound for a second run."""
ZERO = 0.01
"""With an L1 term, rewards this close (fraction of their span) to 0 where the likelihood's
slope is within the L1 weight (the subgradient optimality condition) are held at 0."""


def _lbfgs(f, z0, max_iterations, ftol, gtol):
    """Minimise ``f`` from ``z0`` with optax's L-BFGS; ``(z, iterations, evaluations, done)``.

    Stops like scipy's L-BFGS-B: relative decrease ``<= ftol`` or gradient max-norm ``<= gtol``.
    """
    opt = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(f)

    def step(carry):
        z, state, previous, _, n_eval = carry
        value, grad = value_and_grad(z, state=state)
        updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=f)
        z = optax.apply_updates(z, updates)
        steps = optax.tree.get(state, "num_linesearch_steps")
        scale = jnp.maximum(jnp.maximum(jnp.abs(previous), jnp.abs(value)), 1.0)
        decrease = jnp.isfinite(previous) & ((previous - value) <= ftol * scale)
        flat = jnp.max(jnp.abs(grad)) <= gtol
        return z, state, value, decrease | flat, n_eval + 1 + steps

    def running(carry):
        _, state, _, done, _ = carry
        count = optax.tree.get(state, "count")
        return (count == 0) | ((count < max_iterations) & ~done)

    init = (z0, opt.init(z0), jnp.asarray(jnp.inf), jnp.asarray(False), jnp.asarray(0))
    z, state, _, done, n_eval = jax.lax.while_loop(running, step, init)
    return z, optax.tree.get(state, "count"), n_eval, done


def _candidates(x, lo, span, is_reward):
    """``x``, ``x`` snapped onto bounds within :data:`SNAP`, and that with near-0 rewards at 0."""
    u = (x - lo) / span
    snapped = lo + span * jnp.where(u < SNAP, 0.0, jnp.where(u > 1 - SNAP, 1.0, u))
    sparse = jnp.where(is_reward & (jnp.abs(snapped) < SNAP * span), 0.0, snapped)
    return [x, snapped, sparse]


@partial(jax.jit, static_argnums=(0, 1))
def _solve(spec, max_iterations, z0, lo, span, is_reward, ftol, distance, weights, l1):
    """``z0 [S, R, D]`` (problems x starts) -> end points in parameter units and diagnostics.

    Two phases per start: L-BFGS over all of ``z``; then, with the parameters that ended within
    :data:`HOLD` of a bound and whose gradient points out of the box held on that bound
    (``sigmoid`` only approaches it, ever more slowly), L-BFGS over the others.
    """

    def one(z, d, w, lam):
        def to_x(zz, held):
            lower, upper, zero = held
            x = lo + span * jnp.where(lower, 0.0, jnp.where(upper, 1.0, jax.nn.sigmoid(zz)))
            return jnp.where(zero, 0.0, x)

        def cost(held):
            return lambda zz: -pure_objective(spec, to_x(zz, held), d, w, lam, scan=True)[1]

        free = (jnp.zeros(z.shape, bool),) * 3
        z1, it1, ev1, _ = _lbfgs(cost(free), z, max_iterations, ftol, 1e-9)
        x1 = to_x(z1, free)
        u1 = (x1 - lo) / span
        g = jax.grad(lambda x: pure_objective(spec, x, d, w, lam, scan=True)[0])(x1)  # of eq. 2.5
        g_pen = g - lam * jnp.sign(x1) * is_reward  # of eq. 2.7 (sign(0) = 0)
        held = (
            (u1 < HOLD) & (g_pen < 0),
            (u1 > 1 - HOLD) & (g_pen > 0),
            is_reward & (lam > 0) & (jnp.abs(x1) < ZERO * span) & (jnp.abs(g) <= lam),
        )
        z2, it2, ev2, done = _lbfgs(cost(held), z1, max_iterations, ftol, 1e-9)
        candidates = jnp.stack(
            _candidates(x1, lo, span, is_reward) + _candidates(to_x(z2, held), lo, span, is_reward)
        )
        ll, pen = jax.vmap(lambda t: pure_objective(spec, t, d, w, lam))(candidates)
        best = jnp.argmax(pen)
        return candidates[best], ll[best], pen[best], it1 + it2, ev1 + ev2, done

    starts = jax.vmap(one, in_axes=(0, None, None, None))
    return jax.vmap(starts)(z0, distance, weights, l1)


def fit_batched(
    objectives: Sequence[Objective],
    n_starts: int = 8,
    max_iterations: int = 500,
    tol: float = 1e-12,
    random_state: int | Sequence[int] = 0,
    x0: Sequence[np.ndarray | None] | None = None,
) -> list[FitResult]:
    """Maximise eq. 2.7 for every objective at once: one compiled, vectorised L-BFGS.

    Args:
        objectives: objectives of one model and likelihood, data of one padded shape (e.g.
            from :func:`batch_objectives`); their L1 weights and decision weights may differ.
        n_starts: start points per problem (those of :func:`pmirl.fitting.lbfgs.lbfgs_starts`).
        max_iterations: L-BFGS iterations per start.
        tol: relative decrease of the objective at which a run stops (scipy's ``ftol``).
        random_state: seed of the start points, one for all or one per objective.
        x0: optional first start per objective (None entries: the default starts).

    Returns:
        One :class:`FitResult` per objective, in order; ``optimizer`` is ``"lbfgs-batched"``,
        ``extra`` holds every start's objective and the batch's size and wall time.
    """
    spec, data = stack_objectives(objectives)
    model = spec.model
    if spec.likelihood != "honest":
        raise ValueError(
            f"fit_batched needs the 'honest' likelihood, got {spec.likelihood!r}: the thesis "
            "convention (normalised rewards) has a kink at zero rewards that L-BFGS cannot "
            "cross; fit it with fit_lbfgs or fit_cmaes"
        )
    seeds = seeds_for(random_state, len(objectives))
    x0 = [None] * len(objectives) if x0 is None else list(x0)
    lo, span = model.unit_cube
    starts = np.stack(
        [
            np.stack(objective_starts(o, n_starts, seed, x))
            for o, seed, x in zip(objectives, seeds, x0, strict=True)
        ]
    )
    u = np.clip((starts - lo) / span, EDGE, 1 - EDGE)
    began = time.perf_counter()
    is_reward = np.array([n.endswith(".reward") for n in model.parameter_names])
    z0 = jnp.asarray(np.log(u / (1 - u)))
    out = _solve(spec, int(max_iterations), z0, lo, span, is_reward, tol, *data)
    x, ll, pen, iterations, n_eval, done = (np.asarray(a) for a in out)
    wall = time.perf_counter() - began
    results = []
    for i, obj in enumerate(objectives):
        best = int(np.argmax(np.where(np.isfinite(pen[i]), pen[i], -np.inf)))
        results.append(
            FitResult(
                model=model,
                params=np.clip(x[i, best], model.bounds[:, 0], model.bounds[:, 1]),
                log_likelihood=float(ll[i, best]),
                objective=float(pen[i, best]),
                n_evaluations=int(n_eval[i].sum()),
                converged=bool(done[i, best]),
                message=f"{int(iterations[i, best])} iterations"
                + ("" if done[i, best] else ", stopped at max_iterations"),
                wall_time=wall / len(objectives),
                optimizer="lbfgs-batched",
                n_decisions=obj.n_decisions,
                extra={
                    "start_objectives": pen[i].tolist(),
                    "n_starts": int(pen.shape[1]),
                    "batch_size": len(objectives),
                    "batch_wall_time": wall,
                },
            )
        )
    return results


BATCHED_OPTIONS = ("n_starts", "max_iterations", "tol")
"""The L-BFGS options :func:`fit_batched` takes (those of :func:`pmirl.fitting.fit_lbfgs`)."""
BATCHED_CMAES_OPTIONS = ("sigma0", "popsize", "max_evaluations", "tolfun")
"""The CMA-ES options :func:`pmirl.fitting.batched_cmaes.fit_cmaes_batched` takes (those of
:func:`pmirl.fitting.fit_cmaes` but restarts)."""


def can_batch(method: str, likelihood: str, options: Mapping[str, Any]) -> bool:
    """Whether fits of these settings can run as one batch: L-BFGS with the honest likelihood
    (:func:`fit_batched`), or CMA-ES without restarts, either likelihood
    (:func:`pmirl.fitting.batched_cmaes.fit_cmaes_batched`)."""
    if method == "lbfgs":
        return likelihood == "honest" and set(options) <= set(BATCHED_OPTIONS)
    rest = {k for k, v in options.items() if not (k == "restarts" and not v)}
    return method == "cmaes" and rest <= set(BATCHED_CMAES_OPTIONS)


def fit_all(
    model: ModularModel,
    demos: Demonstrations,
    weights: Sequence[np.ndarray | None],
    method: str = "lbfgs",
    l1: float = 0.0,
    likelihood: str = "honest",
    random_state: Sequence[int] | int = 0,
    options: Mapping[str, Any] | None = None,
    batched: bool = False,
) -> list[FitResult]:
    """One fit of ``model`` per weight vector (e.g. the training trials of each fold).

    With ``batched`` and where :func:`can_batch`, as one batch (:func:`fit_batched` for L-BFGS,
    :func:`pmirl.fitting.batched_cmaes.fit_cmaes_batched` for CMA-ES), else one at a time with
    :func:`pmirl.fitting.fit`; the same answers either way (log likelihood within 1e-4,
    tested). One at a time is the default for L-BFGS: on a CPU, scipy's L-BFGS-B per fit was
    faster than the vectorised batch (whose problems wait for the slowest;
    benchmarks/bench_study.py, docs/speed.md); the batched CMA-ES is several times faster than
    pycma's (whose own Python costs more than the small objectives).
    """
    options = dict(options or {})
    seeds = seeds_for(random_state, len(weights))
    if batched and can_batch(method, likelihood, options) and len(weights) > 1:
        objectives = batch_objectives(model, [demos] * len(weights), weights, l1, likelihood)
        if method == "cmaes":
            options.pop("restarts", None)
            return fit_cmaes_batched(objectives, random_state=seeds, **options)
        return fit_batched(objectives, random_state=seeds, **options)
    from pmirl.fitting import fit  # lazily: pmirl.fitting may import this module

    return [
        fit(
            model,
            demos,
            method=method,
            l1=l1,
            random_state=seed,
            objective=Objective(model, demos, l1=l1, weights=w, likelihood=likelihood),
            **options,
        )
        for w, seed in zip(weights, seeds, strict=True)
    ]
