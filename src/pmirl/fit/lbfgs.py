"""L-BFGS-B (scipy) with the exact JAX gradient, restarted from several seeded points."""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from pmirl.fit.result import FitResult
from pmirl.objective import Objective


def fit_lbfgs(
    objective: Objective,
    x0: np.ndarray | None = None,
    n_starts: int = 8,
    max_iterations: int = 500,
    tol: float = 1e-10,
    random_state: int = 0,
) -> FitResult:
    """Maximise eq. 2.7 with L-BFGS-B from ``n_starts`` points.

    The first start is ``x0`` (or the centre of the bounds); the others are drawn uniformly in
    the bounds from ``np.random.default_rng(random_state)``. The best end point wins.
    """
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")
    model = objective.model
    bounds = model.bounds
    rng = np.random.default_rng(random_state)
    first = bounds.mean(axis=1) if x0 is None else model.check_theta(x0)
    starts = [first] + [rng.uniform(bounds[:, 0], bounds[:, 1]) for _ in range(n_starts - 1)]
    start_time = time.perf_counter()
    n_eval_before = objective.n_evaluations

    def cost(x):
        value, grad = objective.value_and_grad(x)
        if not np.isfinite(value):
            return np.inf, np.zeros_like(x)
        return -value, -grad

    runs = []
    for s in starts:
        res = minimize(
            cost,
            np.clip(s, bounds[:, 0], bounds[:, 1]),
            jac=True,
            method="L-BFGS-B",
            bounds=[tuple(b) for b in bounds],
            options={"maxiter": max_iterations, "ftol": tol, "gtol": 1e-8},
        )
        runs.append(res)
    best = min(runs, key=lambda r: r.fun)
    theta = np.clip(best.x, bounds[:, 0], bounds[:, 1])
    ll, pen = objective.batch(theta[None])
    return FitResult(
        model=model,
        params=theta,
        log_likelihood=float(ll[0]),
        objective=float(pen[0]),
        n_evaluations=objective.n_evaluations - n_eval_before,
        converged=bool(best.success),
        message=str(best.message),
        wall_time=time.perf_counter() - start_time,
        optimizer="lbfgs",
        n_decisions=objective.n_decisions,
        extra={"start_objectives": [float(-r.fun) for r in runs]},
    )
