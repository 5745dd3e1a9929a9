"""CMA-ES (Hansen's pycma, the optimizer the thesis used) over the batched objective.

The search runs in the unit cube (each parameter mapped linearly from its bounds to [0, 1]) so
that one step size suits rewards and discounts alike; bounds are enforced by pycma. Every
generation's whole population is evaluated in one batched call. Seeded, silent, and it writes
no ``outcmaes/`` files (pycma otherwise seeds from the clock and logs to disk).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from pmirl.fitting.result import FitResult
from pmirl.objective import Objective


def _unit_maps(model):
    lo, span = model.unit_cube
    return (lambda u: lo + np.clip(u, 0.0, 1.0) * span), (lambda x: (x - lo) / span)


def _cma_options(random_state, verbose, max_evaluations, tolfun, popsize, restarts=0) -> dict:
    """pycma's options: the unit cube, seeded, silent, no files on disk.

    Without restarts the normal draws come from a generator of the fit's own,
    ``RandomState(seed).randn``, the very stream ``np.random.seed(seed)`` gives NumPy's global
    generator (pycma's default), so the fit is the same and fits may run in threads
    (:mod:`pmirl.fitting.pool`). With restarts pycma seeds the global generator again for each
    restart, so it keeps its default there.
    """
    seed = int(random_state) + 1  # pycma treats seed 0 as "from the clock"
    options = {
        "bounds": [0.0, 1.0],
        "seed": seed,
        "verbose": 1 if verbose else -9,
        "verb_log": 0,
        "verb_disp": 100 if verbose else 0,
        "maxfevals": int(max_evaluations),
        "tolfun": tolfun,
        "tolx": 1e-10,
    }
    if popsize:
        options["popsize"] = int(popsize)
    if not restarts:
        options["randn"] = np.random.RandomState(seed).randn
        options["seed"] = np.nan  # pycma: leave the global generator alone
    return options


def fit_cmaes(
    objective: Objective,
    x0: np.ndarray | None = None,
    sigma0: float = 0.3,
    popsize: int | None = None,
    max_evaluations: int = 20_000,
    restarts: int = 0,
    restart_strategy: str = "ipop",
    tolfun: float = 1e-9,
    random_state: int = 0,
    verbose: bool = False,
) -> FitResult:
    """Maximise eq. 2.7 with CMA-ES.

    Args:
        objective: the bound objective.
        x0: start point in parameter units (default: the centre of the bounds).
        sigma0: initial step size in the unit cube.
        popsize: population size (default pycma's ``4 + 3 ln D``).
        max_evaluations: budget over all restarts.
        restarts: number of restarts after the first run (0: none).
        restart_strategy: ``"ipop"`` (population doubles each restart) or ``"bipop"``.
        tolfun: stop when the objective changes less than this.
        random_state: seed (pycma otherwise seeds from the clock).
        verbose: print pycma's progress.
    """
    if restart_strategy not in ("ipop", "bipop"):
        raise ValueError(f"restart_strategy must be 'ipop' or 'bipop', got '{restart_strategy}'")
    model = objective.model
    to_x, to_u = _unit_maps(model)
    u0 = np.full(model.n_parameters, 0.5) if x0 is None else to_u(model.check_theta(x0))
    start = time.perf_counter()
    best = {"f": np.inf, "u": u0.copy()}
    n_eval_before = objective.n_evaluations

    def batch_cost(us):
        us = np.asarray(us, dtype=np.float64)
        _, penalized = objective.batch(to_x(us))  # row by row the same as each to_x(u)
        cost = -penalized
        cost = np.where(np.isfinite(cost), cost, np.inf)
        i = int(np.argmin(cost))
        if cost[i] < best["f"]:
            best["f"], best["u"] = float(cost[i]), us[i].copy()
        return cost.tolist()

    import cma  # here, not at module level: it takes ~0.4 s to import (and matplotlib)

    options = _cma_options(random_state, verbose, max_evaluations, tolfun, popsize, restarts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycma's "flat fitness" chatter; recorded in message
        es = cma.fmin2(
            None,
            u0,
            sigma0,
            options=options,
            restarts=int(restarts),
            bipop=restart_strategy == "bipop",
            parallel_objective=batch_cost,
        )[1]
    stop = es.stop()
    theta = to_x(best["u"])
    ll, pen = objective.values_at(theta)
    return FitResult(
        model=model,
        params=theta,
        log_likelihood=ll,
        objective=pen,
        n_evaluations=objective.n_evaluations - n_eval_before,
        converged=any(k in stop for k in ("tolfun", "tolx", "tolfunhist", "tolstagnation")),
        message=", ".join(f"{k}={v}" for k, v in stop.items()) or "stopped",
        wall_time=time.perf_counter() - start,
        optimizer="cmaes",
        n_decisions=objective.n_decisions,
        extra={"restarts": int(restarts), "restart_strategy": restart_strategy},
    )
