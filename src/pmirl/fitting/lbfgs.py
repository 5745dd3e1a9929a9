"""L-BFGS-B (scipy) with the exact JAX gradient, restarted from several seeded points.

Each run works in the unit cube (every parameter mapped linearly from its bounds to [0, 1]), so
that one step is the same size for a reward bounded by ``eta_max`` and for a discount in [0, 1].
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from pmirl.fitting.result import FitResult
from pmirl.model import ModularModel
from pmirl.objective import Objective


def lbfgs_starts(model: ModularModel, n_starts: int, random_state: int = 0) -> list[np.ndarray]:
    """Start points for multi-start L-BFGS: the centre of the bounds, then random points.

    Random rewards are drawn in a tenth of their bounds (with ``estimate_eta`` the bounds are
    ``eta_max`` wide: a start at full scale is a saturated softmax whose flat regions stall the
    search), discounts in the middle 90% of their bounds, radii anywhere in theirs.
    """
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")
    rng = np.random.default_rng(random_state)
    bounds = model.bounds
    lo, hi = bounds[:, 0].copy(), bounds[:, 1].copy()
    centre = 0.5 * (lo + hi)
    span = hi - lo
    for j, name in enumerate(model.parameter_names):
        if name.endswith(".reward"):
            lo[j], hi[j] = centre[j] - 0.05 * span[j], centre[j] + 0.05 * span[j]
        elif name.endswith(".discount"):
            lo[j], hi[j] = lo[j] + 0.05 * span[j], hi[j] - 0.05 * span[j]
    return [centre] + [rng.uniform(lo, hi) for _ in range(n_starts - 1)]


def objective_starts(
    objective: Objective, n_starts: int, random_state: int = 0, x0: np.ndarray | None = None
) -> list[np.ndarray]:
    """:func:`lbfgs_starts` for an objective: ``x0`` first when given; with the thesis
    likelihood the centre's rewards are nudged off 0 (normalised rewards are undefined there)."""
    model = objective.model
    starts = lbfgs_starts(model, n_starts, random_state)
    if getattr(objective, "likelihood", "honest") == "thesis":
        rewards = [j for j, n in enumerate(model.parameter_names) if n.endswith(".reward")]
        starts[0] = starts[0].copy()
        starts[0][rewards] += 0.01 * (model.bounds[rewards, 1] - model.bounds[rewards, 0])
    if x0 is not None:
        starts = [model.check_theta(x0)] + starts[: n_starts - 1]
    return starts


def _run_unit_cube(objective: Objective, x0: np.ndarray, max_iterations: int, tol: float):
    """One L-BFGS-B run in the unit cube; scipy's result with ``x`` in parameter units."""
    bounds = objective.model.bounds
    lo, span = objective.model.unit_cube

    def cost(u):
        value, grad = objective.value_and_grad(lo + np.clip(u, 0.0, 1.0) * span)
        if not np.isfinite(value):
            return np.inf, np.zeros_like(u)
        return -value, -grad * span

    res = minimize(
        cost,
        np.clip((x0 - lo) / span, 0.0, 1.0),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * lo.size,
        options={"maxiter": int(max_iterations), "ftol": tol, "gtol": 1e-9},
    )
    res.x = np.clip(lo + np.clip(res.x, 0.0, 1.0) * span, bounds[:, 0], bounds[:, 1])
    return res


def fit_lbfgs(
    objective: Objective,
    x0: np.ndarray | None = None,
    n_starts: int = 8,
    max_iterations: int = 500,
    tol: float = 1e-10,
    random_state: int = 0,
) -> FitResult:
    """Maximise eq. 2.7 with L-BFGS-B from the :func:`lbfgs_starts` (``x0`` first when given).

    The best end point wins; every start's objective is kept in ``extra["start_objectives"]``.
    """
    starts = objective_starts(objective, n_starts, random_state, x0)
    start_time = time.perf_counter()
    before = objective.n_evaluations
    runs = [_run_unit_cube(objective, s, max_iterations, tol) for s in starts]
    return lbfgs_result(objective, runs, before, start_time)


def lbfgs_result(
    objective: Objective, runs: list, before: int, started: float, wall_time: float | None = None
) -> FitResult:
    """The :class:`FitResult` of L-BFGS-B ``runs`` (scipy results, ``x`` in parameter units)
    on ``objective``: the best end point, its log likelihood and objective, the evaluations
    since ``before`` and the time since ``started`` (or ``wall_time``)."""
    best = min(runs, key=lambda r: r.fun)
    ll, pen = objective.values_at(best.x)
    return FitResult(
        model=objective.model,
        params=best.x,
        log_likelihood=ll,
        objective=pen,
        n_evaluations=objective.n_evaluations - before,
        converged=bool(best.success),
        message=str(best.message),
        wall_time=time.perf_counter() - started if wall_time is None else wall_time,
        optimizer="lbfgs",
        n_decisions=objective.n_decisions,
        extra={"start_objectives": [float(-r.fun) for r in runs], "n_starts": len(runs)},
    )
