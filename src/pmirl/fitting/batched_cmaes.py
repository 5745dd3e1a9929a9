"""Many CMA-ES fits at once: one compiled CMA-ES vectorised over a stack of problems.

Table 4.1's 60 fits (3 tasks x 10 layouts x 2 settings) and the in-sample fits of Table 4.2
are small: a generation evaluates 8 parameter vectors on a few thousand decisions, a fraction
of a millisecond of XLA, while pycma's own Python costs ~0.7 ms a generation under the GIL
(``docs/speed.md``). :func:`fit_cmaes_batched` runs the whole CMA-ES in JAX instead: every
problem's generation (sampling, the batched objective, the update) is one step of a compiled
loop vectorised over *slots*; between chunks of generations the host puts the next waiting
problem into every slot whose problem has stopped, so that a long fit does not keep the
others' slots idle.

The algorithm is Hansen's CMA-ES as in "The CMA Evolution Strategy: A Tutorial" (Hansen 2016,
arXiv:1604.00772, Table 1 and eq. 46 to 53): active covariance update (negative weights),
cumulative step-size adaptation, and pycma's population ``4 + floor(3 ln D)``, positive weights,
``c1`` and ``cc`` (pycma adds small offsets to the tutorial's ``c_mu`` and step-size damping).
The search runs in the unit cube with pycma's bound handling (its
``BoxConstraintsLinQuadTransformation``: the identity inside, quadratic near the bounds,
periodic outside), from the start point and step size of :func:`pmirl.fitting.fit_cmaes`. It
stops like pycma: ``tolfun`` (the population's and the last ``10 + 30 D / popsize``
generations' best values within it), ``tolx``, ``maxfevals``, ``tolflatfitness``, and on an
ill-conditioned covariance; the result is the best parameter vector evaluated. It is written
here rather than taken from a library because it must run as one vectorised program over
problems whose data differ (evosax's CMA-ES would bring flax and orbax for a hundred lines).

The random draws are JAX's, so a fit is not pycma's fit draw for draw: the answers agree with
:func:`pmirl.fitting.fit_cmaes` (log likelihood within 1e-4 per fit on problems with one
optimum, tested; where a problem has several, either may find the better one). A problem's
result depends on its own seed, not on the chunk length or which problems share the batch
(bit for bit, tested); with another number of slots XLA may round the sums differently.
"""

from __future__ import annotations

import math
import time
from functools import partial
from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.fitting.result import FitResult
from pmirl.fitting.stack import seeds_for, stack_objectives
from pmirl.objective import Objective, pure_objective

MARGIN = 0.05
"""Width of pycma's quadratic bound region in the unit cube (``max(1, |bound|) / 20``)."""
TOLX = 1e-10
"""pycma's ``tolx`` as :func:`pmirl.fitting.fit_cmaes` sets it."""
REASONS = ("running", "tolfun", "tolx", "maxfevals", "tolflatfitness", "ill-conditioned")
"""Why a problem stopped (the message of its :class:`FitResult`)."""


class _Constants(NamedTuple):
    """Strategy parameters of Hansen's tutorial for dimension ``n`` and population ``lam``."""

    n: int
    lam: int
    mu: int
    weights: tuple[float, ...]  # [lam]: positive for the mu best, negative (active) for the others
    mueff: float
    cs: float
    ds: float
    cc: float
    c1: float
    cmu: float
    chi_n: float
    history: int  # pycma's fit.hist length for tolfun


def constants(n: int, popsize: int | None = None) -> _Constants:
    """The tutorial's default strategy parameters (Table 1, eq. 49 to 53) for ``n`` dimensions."""
    lam = int(popsize) if popsize else 4 + int(3 * math.log(n))
    mu = lam // 2
    raw = math.log((lam + 1) / 2) - np.log(np.arange(1, lam + 1))
    pos, neg = raw[:mu], raw[mu:]
    mueff = pos.sum() ** 2 / (pos**2).sum()
    mueff_neg = neg.sum() ** 2 / (neg**2).sum() if len(neg) else 0.0
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    alpha_neg = min(1 + c1 / cmu, 1 + 2 * mueff_neg / (mueff + 2), (1 - c1 - cmu) / (n * cmu))
    weights = np.concatenate([pos / pos.sum(), alpha_neg * neg / np.abs(neg).sum()])
    cs = (mueff + 2) / (n + mueff + 5)
    return _Constants(
        n=n,
        lam=lam,
        mu=mu,
        weights=tuple(float(v) for v in weights),
        mueff=float(mueff),
        cs=float(cs),
        ds=float(1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs),
        cc=float((4 + mueff / n) / (n + 4 + 2 * mueff / n)),
        c1=float(c1),
        cmu=float(cmu),
        chi_n=math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2)),
        history=int(10 + 30 * n / lam),
    )


def to_unit_cube(x):
    """pycma's bound transformation onto ``[0, 1]`` (``BoxConstraintsLinQuadTransformation``).

    The identity on ``[a, 1 - a]`` (``a`` = :data:`MARGIN`), quadratic to the bounds and a
    continuous, differentiable, periodic continuation outside ``[-a, 1 + a]``.
    """
    a = MARGIN
    period, start = 2 * (1 + 2 * a), -2 * a - 0.5
    far = (x < start) | (x > 1 + 2 * a + 0.5)
    y = jnp.where(far, x - period * jnp.floor((x - start) / period), x)
    y = jnp.where(y > 1 + a, y - 2 * (y - 1 - a), y)
    y = jnp.where(y < -a, y + 2 * (-a - y), y)
    y = jnp.where(y < a, (y + a) ** 2 / (4 * a), y)
    return jnp.where(y > 1 - a, 1 - (y - (1 + a)) ** 2 / (4 * a), y)


class _State(NamedTuple):
    """One problem's CMA-ES state (every field gets a leading slot axis)."""

    mean: jnp.ndarray  # [D] genotype (the unit cube before to_unit_cube)
    sigma: jnp.ndarray
    cov: jnp.ndarray  # [D, D]
    basis: jnp.ndarray  # [D, D] eigenvectors of cov
    scale: jnp.ndarray  # [D] square roots of its eigenvalues
    ps: jnp.ndarray
    pc: jnp.ndarray
    generation: jnp.ndarray
    evaluations: jnp.ndarray
    best_cost: jnp.ndarray
    best_u: jnp.ndarray  # [D] in the unit cube
    history: jnp.ndarray  # [H] best cost of the last H generations (newest first)
    flat_generations: jnp.ndarray  # generations in a row with a flat best three quarters
    reason: jnp.ndarray  # index into REASONS; 0 while running
    seed: jnp.ndarray  # the draws of generation g: fold_in(PRNGKey(seed), g)


def start_state(u0: np.ndarray, sigma0: float, seed: int, c: _Constants) -> _State:
    """The state before the first generation (``u0`` in the unit cube), as NumPy arrays of
    fixed types (so that every chunk call has one signature: no recompilation)."""
    n = len(u0)
    u0 = np.asarray(u0, np.float64)
    return _State(
        mean=u0.copy(),
        sigma=np.float64(sigma0),
        cov=np.eye(n),
        basis=np.eye(n),
        scale=np.ones(n),
        ps=np.zeros(n),
        pc=np.zeros(n),
        generation=np.int64(0),
        evaluations=np.int64(0),
        best_cost=np.float64(np.inf),
        best_u=u0.copy(),
        history=np.full(c.history, np.inf),
        flat_generations=np.int64(0),
        reason=np.int64(0),
        seed=np.uint32(seed % 2**32),
    )


def _update(c: _Constants, s: _State, ys: jnp.ndarray, costs: jnp.ndarray) -> _State:
    """One generation's update of mean, paths, covariance and step size from the steps
    ``ys = (x - mean) / sigma`` and their costs (tutorial, Table 1, active update eq. 46-47)."""
    order = jnp.argsort(costs)
    y = ys[order]
    w = jnp.asarray(c.weights)
    y_w = w[: c.mu] @ y[: c.mu]
    mean = s.mean + s.sigma * y_w
    inv_sqrt = (s.basis / s.scale) @ s.basis.T
    ps = (1 - c.cs) * s.ps + math.sqrt(c.cs * (2 - c.cs) * c.mueff) * inv_sqrt @ y_w
    g = s.generation + 1
    norm = jnp.linalg.norm(ps) / jnp.sqrt(1 - (1 - c.cs) ** (2 * g))
    h = (norm < (1.4 + 2 / (c.n + 1)) * c.chi_n).astype(jnp.float64)
    pc = (1 - c.cc) * s.pc + h * math.sqrt(c.cc * (2 - c.cc) * c.mueff) * y_w
    mahalanobis = jnp.sum((y @ inv_sqrt) ** 2, axis=1)
    w_cov = jnp.where(w >= 0, w, w * c.n / jnp.maximum(mahalanobis, 1e-300))
    rank_mu = (w_cov[:, None] * y).T @ y
    decay = 1 + c.c1 * (1 - h) * c.cc * (2 - c.cc) - c.c1 - c.cmu * w.sum()
    cov = decay * s.cov + c.c1 * jnp.outer(pc, pc) + c.cmu * rank_mu
    cov = (cov + cov.T) / 2
    sigma = s.sigma * jnp.exp(c.cs / c.ds * (jnp.linalg.norm(ps) / c.chi_n - 1))
    values, basis = jnp.linalg.eigh(cov)
    return s._replace(
        mean=mean,
        sigma=sigma,
        cov=cov,
        basis=basis,
        scale=jnp.sqrt(jnp.maximum(values, 1e-300)),
        ps=ps,
        pc=pc,
        generation=g,
    )


def _stopped(c: _Constants, s: _State, costs, sigma0, tolfun, max_evaluations) -> jnp.ndarray:
    """pycma's termination tests after a generation: 0, or the index in :data:`REASONS` of the
    first that holds (``costs`` sorted; ``s.history`` holds this generation's best first)."""
    recent = jnp.arange(c.history) < s.generation
    history_range = (
        jnp.where(recent, s.history, -jnp.inf).max() - jnp.where(recent, s.history, jnp.inf).min()
    )
    flat = (costs[-1] - costs[0] < tolfun) & (history_range < tolfun)
    steps = s.sigma * jnp.sqrt(jnp.diag(s.cov))
    tiny = jnp.all(steps < TOLX) & jnp.all(s.sigma * jnp.abs(s.pc) < TOLX)
    spent = s.evaluations >= max_evaluations
    bad = (
        ~jnp.all(jnp.isfinite(s.cov))
        | (s.scale.max() ** 2 > 1e14 * s.scale.min() ** 2)  # pycma's tolconditioncov
        | jnp.any(steps > 1e3 * sigma0)  # pycma's tolfacupx
    )
    tests = jnp.stack([flat, tiny, spent, s.flat_generations > 1, bad])
    return jnp.where(jnp.any(tests), jnp.argmax(tests) + 1, 0)


def _generation(c: _Constants, spec, lo, span, limits, s: _State, data):
    """One generation of one problem (a stopped problem's state is returned unchanged)."""
    distance, weights, l1 = data
    key = jax.random.fold_in(jax.random.PRNGKey(s.seed), s.generation)
    z = jax.random.normal(key, (c.lam, c.n))
    ys = (z * s.scale) @ s.basis.T
    u = to_unit_cube(s.mean + s.sigma * ys)
    _, pen = jax.vmap(lambda uu: pure_objective(spec, lo + uu * span, distance, weights, l1))(u)
    costs = jnp.where(jnp.isfinite(pen), -pen, jnp.inf)
    i = jnp.argmin(costs)
    better = costs[i] < s.best_cost
    ranked = jnp.sort(costs)
    flat = ranked[0] >= ranked[int(0.75 * c.lam)]  # pycma's flat fitness
    new = _update(c, s, ys, costs)._replace(
        evaluations=s.evaluations + c.lam,
        best_cost=jnp.where(better, costs[i], s.best_cost),
        best_u=jnp.where(better, u[i], s.best_u),
        history=jnp.roll(s.history, 1).at[0].set(costs[i]),
        flat_generations=jnp.where(flat, s.flat_generations + 1, 0),
    )
    new = new._replace(reason=_stopped(c, new, ranked, *limits))
    return jax.tree.map(lambda a, b: jnp.where(s.reason > 0, a, b), s, new)


@partial(jax.jit, static_argnums=(0, 1, 2))
def _chunk(c, spec, length, states, slot_problem, lo, span, limits, *data):
    """``length`` generations of every slot; slot ``i`` works on problem ``slot_problem[i]``;
    ``limits = (sigma0, tolfun, max_evaluations)``."""
    slot_data = jax.tree.map(lambda a: a[slot_problem], data)  # once per chunk, not per step
    step = jax.vmap(lambda s, d: _generation(c, spec, lo, span, limits, s, d))
    return jax.lax.fori_loop(0, length, lambda _, st: step(st, slot_data), states)


def _run(c, spec, bounds, starts, limits, data, slots, chunk):
    """Every problem to its end: slots get the next waiting problem between chunks (the
    states travel as NumPy arrays; a stopped slot's state no longer changes)."""
    lo, span = bounds
    n_problems = len(starts)
    slots = max(1, min(int(slots), n_problems))
    waiting = list(range(slots, n_problems))
    slot_problem = np.arange(slots)
    states = _State(*(np.stack(field) for field in zip(*starts[:slots], strict=True)))
    finished: dict[int, _State] = {}
    while len(finished) < n_problems:
        out = _chunk(c, spec, int(chunk), states, slot_problem, lo, span, limits, *data)
        states = _State(*(np.array(a) for a in out))
        for i in np.flatnonzero(states.reason > 0):
            p = int(slot_problem[i])
            if p in finished:
                continue
            finished[p] = _State(*(a[i].copy() for a in states))
            if waiting:
                slot_problem[i] = waiting.pop(0)
                for a, b in zip(states, starts[slot_problem[i]], strict=True):
                    a[i] = b
    return [finished[p] for p in range(n_problems)]


def fit_cmaes_batched(
    objectives: list[Objective],
    x0: list[np.ndarray | None] | None = None,
    sigma0: float = 0.3,
    popsize: int | None = None,
    max_evaluations: int = 20_000,
    tolfun: float = 1e-9,
    random_state: int | list[int] = 0,
    slots: int = 16,
    chunk: int = 20,
) -> list[FitResult]:
    """Maximise eq. 2.7 for every objective with CMA-ES, all in one compiled program.

    Args:
        objectives: objectives of one model and likelihood on data of one padded shape
            (:func:`pmirl.fitting.stack.batch_objectives`); L1 and decision weights may differ.
        x0: per objective a start point in parameter units (None: the centre of the bounds).
        sigma0: initial step size in the unit cube.
        popsize: population size (default ``4 + floor(3 ln D)``, pycma's).
        max_evaluations: budget of each fit.
        tolfun: stop when the population's and the recent generations' best costs lie within it.
        random_state: seed, one for all or one per objective (each fit's draws depend on its
            seed only).
        slots: problems computed side by side (a stopped one's slot takes the next); part of
            the compiled shape, so keep it fixed where results must match bit for bit.
        chunk: generations between the host's looks at which problems have stopped.

    Returns:
        One :class:`FitResult` per objective, in order (``optimizer="cmaes-batched"``).
    """
    spec, data = stack_objectives(objectives)
    model = spec.model
    c = constants(model.n_parameters, popsize)
    lo, span = model.unit_cube
    seeds = seeds_for(random_state, len(objectives))
    x0 = [None] * len(objectives) if x0 is None else list(x0)
    if len(x0) != len(objectives):
        raise ValueError(f"x0 has {len(x0)} start points for {len(objectives)} objectives")
    starts = [
        start_state(
            np.full(model.n_parameters, 0.5) if x is None else (model.check_theta(x) - lo) / span,
            sigma0,
            seed,
            c,
        )
        for x, seed in zip(x0, seeds, strict=True)
    ]
    began = time.perf_counter()
    limits = (float(sigma0), float(tolfun), int(max_evaluations))
    ends = _run(c, spec, (lo, span), starts, limits, data, slots, chunk)
    wall = time.perf_counter() - began
    size = len(objectives)
    return [
        _result(obj, end, lo, span, wall, size) for obj, end in zip(objectives, ends, strict=True)
    ]


def _result(objective: Objective, end: _State, lo, span, wall: float, size: int) -> FitResult:
    model = objective.model
    theta = lo + np.clip(end.best_u, 0.0, 1.0) * span
    ll, pen = objective.values_at(theta)
    reason = REASONS[int(end.reason)]
    return FitResult(
        model=model,
        params=theta,
        log_likelihood=ll,
        objective=pen,
        n_evaluations=int(end.evaluations),
        converged=reason in ("tolfun", "tolx"),
        message=f"{reason} after {int(end.generation)} generations",
        wall_time=wall / size,
        optimizer="cmaes-batched",
        n_decisions=objective.n_decisions,
        extra={"batch_size": size, "batch_wall_time": wall},
    )
