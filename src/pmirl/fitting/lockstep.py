"""Many small L-BFGS-B fits at once: scipy's algorithm for each, their evaluations batched.

A study's many small fits of one model (Figure 4.7 fits every trial on its own, ~100 decisions
each) spend most of their time in the fixed cost of a compiled objective's call, not in its
arithmetic: on the 2-core machine a value and gradient of ~100 decisions costs ~110 us a call,
of which ~20 us is work (2026-12-16). :func:`fit_lbfgs_many` gives every objective the fit of
:func:`pmirl.fitting.lbfgs.fit_lbfgs` (the same start points, scipy's L-BFGS-B with the same
settings, the best start kept), but drives all runs together through scipy's
reverse-communication step (``scipy.optimize._lbfgsb.setulb``, the loop of scipy's own
``_minimize_lbfgsb``): each round, every run that asks for a point's value and gradient gets it
from one vmapped call per :data:`CHUNK` requests of one shape (:func:`evaluate_requests`).

The algorithm is scipy's, step for step; only the evaluation differs from the one-at-a-time
fit's by rounding (the vmapped program sums in another order, ~1e-12 relative), so iterates can
part in the last bits and the fits agree within ~1e-8 in log likelihood (tested). A chunk has a
fixed size and a row of it does not depend on its place nor on the other rows (tested), so a
fit's numbers do not depend on which fits ran beside it: a work unit of a few fits on a Dask
worker gives the numbers of the same fits among many here.

Why not threads around ``scipy.optimize.minimize``: tried, with each fit in a worker thread
whose objective calls meet the others'. The hand-offs of Python's lock cost as much as the
calls saved (176 fits: 10.2 s one after another, 20 s with 176 threads, 9.2 s at best with 32;
docs/speed.md). Why not :mod:`pmirl.fitting.batched` (optax's L-BFGS in JAX): its problems wait
for the slowest inside the compiled loop, and on a CPU it was slower than scipy per fit.
"""

from __future__ import annotations

import functools
import time
import weakref
from collections import defaultdict
from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np
from scipy.optimize import _lbfgsb
from scipy.optimize._lbfgsb_py import status_messages, task_messages

from pmirl._jax import jax
from pmirl.fitting.lbfgs import fit_lbfgs, lbfgs_result, objective_starts
from pmirl.fitting.result import FitResult
from pmirl.fitting.stack import seeds_for
from pmirl.objective import Objective, _flat_value_and_grad

CHUNK = 8
"""Requests of one shape evaluated per call (the last chunk padded with copies of its last
request): fixed, so that a fit's numbers do not depend on how many requests came together. On
the 2-core machine a call of 8 rows of ~100 decisions cost ~260 us, against 8 x 110 us one at a
time."""
LARGEST = 8192
"""Objectives whose data hold more elements than this (``Objective.data``'s distances) are
fitted one at a time (:func:`pmirl.fitting.lbfgs.fit_lbfgs`): there the work dominates the
call, and the vmapped program is slower per row than the single one. Measured on the 2-core
machine (`benchmarks/bench_study.py`, Figure 4.7): 2,700 to 3,800 elements (~100 decisions)
2.1 to 9.1 times the fits per second; 16,000 (a subject's ~700 decisions) 0.8 times; 61,000
(2,000 decisions) 0.86 times."""
MAXCOR, MAXLS, MAXFUN = 10, 20, 15000
"""scipy's L-BFGS-B defaults (``maxcor``, ``maxls``, ``maxfun``), as :func:`fit_lbfgs` runs it."""
_FG, _NEW_X = 3, 1  # setulb's task codes: wants f and g at x; a new iterate


@partial(jax.jit, static_argnums=0)
def _chunk_value_and_grad(spec, thetas, *data):
    return jax.vmap(lambda theta, *d: _flat_value_and_grad(spec, theta, *d))(thetas, *data)


_LAYOUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _layout(objective: Objective) -> tuple[tuple, Any, list[np.ndarray]]:
    """The objective's spec and data layout (what one compiled call can take), the data's
    tree and its leaves as NumPy arrays; remembered per objective."""
    found = _LAYOUTS.get(objective)
    if found is None:
        leaves, tree = jax.tree_util.tree_flatten(objective.data)
        host = [np.asarray(a) for a in leaves]
        key = (objective.spec, tree, tuple((a.shape, a.dtype.str) for a in host))
        found = _LAYOUTS[objective] = (key, tree, host)
    return found


def evaluate_requests(requests: Sequence[tuple[Objective, np.ndarray]]) -> list[np.ndarray]:
    """``[penalised objective, log likelihood, gradient...]`` of each ``(objective, theta)``
    (what :meth:`pmirl.objective.Objective.value_and_grad` computes), in chunks of
    :data:`CHUNK` requests of one spec and data shape."""
    groups: dict[tuple, list[int]] = defaultdict(list)
    layouts = [_layout(objective) for objective, _ in requests]
    for i, (key, _, _) in enumerate(layouts):
        groups[key].append(i)
    out: list[Any] = [None] * len(requests)
    for members in groups.values():
        spec, tree = requests[members[0]][0].spec, layouts[members[0]][1]
        for start in range(0, len(members), CHUNK):
            chunk = members[start : start + CHUNK]
            rows = chunk + [chunk[-1]] * (CHUNK - len(chunk))
            thetas = np.stack([requests[i][1] for i in rows])
            parts = zip(*(layouts[i][2] for i in rows), strict=True)
            leaves = [np.stack(part) for part in parts]
            data = jax.tree_util.tree_unflatten(tree, leaves)
            values = np.asarray(_chunk_value_and_grad(spec, thetas, *data))
            for row, i in enumerate(chunk):
                out[i] = values[row]
    return out


class _Run:
    """One L-BFGS-B run in the unit cube (as :func:`pmirl.fitting.lbfgs._run_unit_cube`):
    scipy's workspace, driven by :meth:`advance`."""

    def __init__(self, objective: Objective, x0: np.ndarray, max_iterations: int, tol: float):
        lo, span = objective.model.unit_cube
        n = lo.size
        self.objective, self.lo, self.span = objective, lo, span
        self.max_iterations = int(max_iterations)
        self.factr, self.pgtol = tol / np.finfo(float).eps, 1e-9
        self.x = np.clip((x0 - lo) / span, 0.0, 1.0).astype(np.float64)
        self.lower, self.upper = np.zeros(n), np.ones(n)
        self.nbd = np.full(n, 2, dtype=np.int32)  # both bounds
        self.f, self.g = np.array(0.0), np.zeros(n)
        self.wa = np.zeros(2 * MAXCOR * n + 5 * n + 11 * MAXCOR**2 + 8 * MAXCOR)
        self.iwa = np.zeros(3 * n, dtype=np.int32)
        self.task, self.ln_task = np.zeros(2, dtype=np.int32), np.zeros(2, dtype=np.int32)
        self.lsave, self.isave = np.zeros(4, dtype=np.int32), np.zeros(44, dtype=np.int32)
        self.dsave = np.zeros(29)
        self.iterations = self.evaluations = 0
        self.done = False
        self._last: tuple | None = None  # the last point evaluated, its f and g

    def advance(self) -> np.ndarray | None:
        """Step until the run wants a value and gradient (returns the parameter vector to
        evaluate) or stops (returns None; :attr:`done`). A point asked for again is answered
        from the last evaluation, as scipy's ``ScalarFunction`` does."""
        while True:
            _lbfgsb.setulb(
                MAXCOR, self.x, self.lower, self.upper, self.nbd, self.f, self.g, self.factr,
                self.pgtol, self.wa, self.iwa, self.task, self.lsave, self.isave, self.dsave,
                MAXLS, self.ln_task,
            )  # fmt: skip
            if self.task[0] == _FG:
                if self._last is not None and np.array_equal(self.x, self._last[0]):
                    self.f, self.g = self._last[1], self._last[2].copy()  # as scipy: no call
                    continue
                return self.lo + np.clip(self.x, 0.0, 1.0) * self.span
            if self.task[0] != _NEW_X:
                self.done = True
                return None
            self.iterations += 1
            if self.iterations >= self.max_iterations:
                self.task[:] = 5, 504
            elif self.evaluations > MAXFUN:
                self.task[:] = 5, 502

    def answer(self, values: np.ndarray) -> None:
        """Give the run the objective's ``[value, log likelihood, gradient...]`` at the point
        :meth:`advance` asked for (minimised: the negated value and gradient, in the cube)."""
        self.evaluations += 1
        self.objective.n_evaluations += 1
        value = float(values[0])
        if np.isfinite(value):
            self.f, self.g = np.array(-value), -values[2:] * self.span
        else:
            self.f, self.g = np.array(np.inf), np.zeros_like(self.x)
        self._last = (self.x.copy(), self.f, self.g.copy())

    def result(self):
        """scipy's ``OptimizeResult`` fields :func:`lbfgs_result` reads, ``x`` in parameter
        units (clipped to the bounds)."""
        from scipy.optimize import OptimizeResult

        bounds = self.objective.model.bounds
        code = int(self.task[0])
        limited = self.evaluations > MAXFUN or self.iterations >= self.max_iterations
        status = 0 if code == 4 else 1 if limited else 2
        x = np.clip(self.lo + np.clip(self.x, 0.0, 1.0) * self.span, bounds[:, 0], bounds[:, 1])
        message = f"{status_messages[code]}: {task_messages[int(self.task[1])]}"
        return OptimizeResult(
            x=x, fun=float(self.f), nit=self.iterations, nfev=self.evaluations,
            status=status, success=status == 0, message=message,
        )  # fmt: skip


@functools.cache
def driver_works() -> bool:
    """Whether scipy's ``setulb`` takes the calls of :class:`_Run` and gives scipy's answer
    (a private interface: another scipy may change it; then :func:`fit_lbfgs_many` uses
    ``scipy.optimize.minimize``). Checked once, on a two-parameter quadratic."""
    from scipy.optimize import minimize

    class Quadratic:
        model = type("M", (), {"unit_cube": (np.zeros(2), np.ones(2))})()
        n_evaluations = 0

    target = np.array([0.3, 0.8])
    run = _Run(Quadratic(), np.array([0.9, 0.1]), 100, 1e-12)
    try:
        while (x := run.advance()) is not None:
            d = x - target
            run.answer(np.concatenate([[-d @ d, 0.0], -2 * d]))
    except (TypeError, ValueError, AttributeError):
        return False
    quadratic = minimize(
        lambda x: ((x - target) @ (x - target), 2 * (x - target)),
        [0.9, 0.1],
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * 2,
        options={"ftol": 1e-12, "gtol": 1e-9},
    )
    return bool(np.array_equal(run.x, quadratic.x) and run.evaluations == quadratic.nfev)


def run_lockstep(runs: Sequence[_Run]) -> None:
    """Drive ``runs`` to their end together: each round, every run steps to its next request
    and all requests are evaluated by :func:`evaluate_requests`."""
    live = list(runs)
    while live:
        asked = [(run, run.advance()) for run in live]
        live = [run for run, theta in asked if theta is not None]
        if not live:
            return
        requests = [(run.objective, theta) for run, theta in asked if theta is not None]
        for run, values in zip(live, evaluate_requests(requests), strict=True):
            run.answer(values)


def fit_lbfgs_many(
    objectives: Sequence[Objective],
    x0: Sequence[np.ndarray | None] | None = None,
    n_starts: int = 8,
    max_iterations: int = 500,
    tol: float = 1e-10,
    random_state: int | Sequence[int] = 0,
) -> list[FitResult]:
    """:func:`pmirl.fitting.lbfgs.fit_lbfgs` of every objective (its starts, settings and
    result), all runs in lockstep with batched evaluations (module docstring).

    Args:
        objectives: the objectives (any models, likelihoods and sizes; those of one spec and
            data shape share their calls).
        x0: per objective an optional first start (None entries: the default starts).
        n_starts, max_iterations, tol: as :func:`fit_lbfgs`.
        random_state: the start points' seed, one for all or one per objective.

    Objectives larger than :data:`LARGEST` are fitted one at a time by :func:`fit_lbfgs`
    itself (decided per objective, so a fit's numbers still do not depend on its companions).

    Returns:
        One :class:`FitResult` per objective, in order (``wall_time``: the batch's wall time
        shared equally).
    """
    seeds = seeds_for(random_state, len(objectives))
    x0 = [None] * len(objectives) if x0 is None else list(x0)
    together = [i for i, o in enumerate(objectives) if driver_works() and _small(o)]
    out: list[Any] = [None] * len(objectives)
    for i in sorted(set(range(len(objectives))) - set(together)):  # large: one at a time
        out[i] = fit_lbfgs(objectives[i], x0[i], n_starts, max_iterations, tol, seeds[i])
    started = time.perf_counter()
    before = [objectives[i].n_evaluations for i in together]
    runs = []
    for i in together:
        starts = objective_starts(objectives[i], n_starts, seeds[i], x0[i])
        runs.append([_Run(objectives[i], s, max_iterations, tol) for s in starts])
    run_lockstep([run for own in runs for run in own])
    wall = (time.perf_counter() - started) / max(len(together), 1)
    for i, own, n in zip(together, runs, before, strict=True):
        out[i] = lbfgs_result(objectives[i], [run.result() for run in own], n, started, wall)
    return out


def _small(objective: Objective) -> bool:
    """Whether the objective's distances hold at most :data:`LARGEST` elements."""
    return sum(np.size(a) for a in jax.tree_util.tree_leaves(objective.data[0])) <= LARGEST
