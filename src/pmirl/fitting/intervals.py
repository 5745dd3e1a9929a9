"""Likelihood-based intervals: does the data determine each parameter?

One module for every interval of the package, at a chosen level (default 95%):

- **profile** (:func:`profile_intervals`): the profile likelihood. For parameter ``j`` on a grid
  over its bounds, maximise the objective over all other parameters (L-BFGS-B, warm-started
  along the grid); the interval is the set of values whose profile lies within
  ``chi2_1(level) / 2`` of the maximum (1.92 for 95%), with crossings interpolated linearly
  between grid points. It is honest at bounds and for flat directions: a discount that the data
  cannot pin down gets a wide interval (thesis Table 4.1).
- **Wald** (:func:`hessian_intervals`): ``theta +- z * se`` from the observed information (the
  negative Hessian of the log likelihood of eq. 2.5, by autodiff), clipped to the bounds. Fast,
  but only valid for interior, well-determined optima.
- **delta method** (:func:`delta_covariance`, :func:`derived_intervals`): Wald intervals of
  smooth functions of the parameters, e.g. the normalised rewards ``w = u / sum |u|`` and
  ``eta = sum |u|`` of a model with scaled rewards ``u`` (eq. 2.3 with eta folded into the
  rewards); the Jacobian is taken by ``jax.jacfwd``.

Every Wald interval uses the same covariance (:func:`information_covariance`): the
pseudo-inverse of the information on the free parameters. Directions the information does not
determine (eigenvalues ``<= 1e-10`` times the largest) give an infinite standard error to every
quantity that loads on them, i.e. the whole range.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import minimize
from scipy.stats import chi2, norm

from pmirl._jax import jax, jnp
from pmirl._threads import single_threaded_blas
from pmirl.model import ModularModel
from pmirl.objective import Objective

SINGULAR = 1e-10
"""Relative eigenvalue below which a direction of the information counts as undetermined."""


def z_value(level: float) -> float:
    """The two-sided normal quantile of ``level`` (1.96 for 95%)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    return float(norm.ppf(0.5 + level / 2))


def information_covariance(
    hessian: np.ndarray, free: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Covariance ``[D, D]`` (pseudo-inverse of ``-hessian`` on the ``free`` parameters, 0
    elsewhere) and the ``[D, K]`` undetermined directions of the information."""
    info = -0.5 * (np.asarray(hessian, dtype=np.float64) + np.asarray(hessian).T)
    d = info.shape[0]
    free = np.ones(d, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    cov = np.zeros((d, d))
    if not free.any():
        return cov, np.zeros((d, 0))
    eigval, eigvec = np.linalg.eigh(info[np.ix_(free, free)])
    good = eigval > SINGULAR * max(float(np.abs(eigval).max()), 1e-300)
    cov[np.ix_(free, free)] = (eigvec[:, good] / eigval[good]) @ eigvec[:, good].T
    flat = np.zeros((d, int((~good).sum())))
    flat[free] = eigvec[:, ~good]
    return cov, flat


def delta_covariance(
    function: Callable,
    theta: np.ndarray,
    hessian: np.ndarray,
    free: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The delta method: value, covariance and standard errors of ``function(theta)``.

    Args:
        function: a JAX-traceable map of the ``[D]`` parameters to ``[K]`` quantities.
        theta: the fitted parameters.
        hessian: ``[D, D]`` Hessian of the log likelihood at ``theta``.
        free: ``[D]`` which parameters vary (the others, e.g. at a bound, are held fixed).

    Returns:
        ``value [K]``, ``covariance [K, K]`` (``J C J^T`` with ``J = jax.jacfwd(function)``)
        and ``se [K]``, infinite for a quantity that loads on an undetermined direction.
    """
    x = jnp.asarray(theta, dtype=jnp.float64)
    value = np.atleast_1d(np.asarray(function(x), dtype=np.float64))
    jac = np.asarray(jax.jacfwd(function)(x), dtype=np.float64).reshape(value.size, x.size)
    cov, flat = information_covariance(hessian, free)
    covariance = jac @ cov @ jac.T
    se = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    if flat.size:
        size = np.maximum(np.abs(jac).max(axis=1), 1e-300)
        loads = np.abs(jac @ flat).max(axis=1) > 1e-6 * size
        se = np.where(loads & (np.abs(jac).max(axis=1) > 0), np.inf, se)
    return value, covariance, se


def hessian_intervals(
    objective: Objective, theta: np.ndarray, level: float = 0.95
) -> dict[str, tuple[float, float]]:
    """Wald intervals of every parameter from the observed information at ``theta``."""
    bounds = objective.model.bounds
    _, _, se = delta_covariance(lambda x: x, theta, objective.hessian(theta))
    z = z_value(level)
    return {
        name: (
            float(max(theta[j] - z * se[j], bounds[j, 0])),
            float(min(theta[j] + z * se[j], bounds[j, 1])),
        )
        for j, name in enumerate(objective.model.parameter_names)
    }


# ----- the normalised rewards of a scaled-reward model -----------------------------------------


def _index(model: ModularModel, name: str) -> int | None:
    names = model.parameter_names
    return names.index(name) if name in names else None


def one_sided_interval(
    bounds: tuple[float, float], value: float, slope: float, curvature: float, drop: float
) -> tuple[float, float]:
    """Interval of a parameter held at a bound: from the bound inwards until the local
    quadratic model ``g d - c d**2 / 2`` of the log likelihood (``d`` the distance inwards,
    ``g`` the slope inwards from ``slope``, ``c = curvature = -H_jj``) has dropped by
    ``drop``; the whole range if it never does."""
    lo, hi = bounds
    inward = 1.0 if abs(value - lo) <= abs(hi - value) else -1.0
    a, b = 0.5 * curvature, -inward * slope  # drop(d) = b d + a d^2, first d > 0 reaching drop
    disc = b * b + 4 * a * drop
    if a == 0:
        d = drop / b if b > 0 else np.inf
    elif disc >= 0 and (a > 0 or b > 0):
        d = (-b + np.sqrt(disc)) / (2 * a)
    else:
        d = np.inf
    reach = float(value + inward * d)
    if inward > 0:
        return float(value), float(min(reach, hi))
    return float(max(reach, lo)), float(value)


def normalized_reward_map(model: ModularModel) -> Callable:
    """``theta -> [w_1..w_M, log eta]`` of a scaled-reward model: ``w = u / sum |u|``,
    ``eta = sum |u|`` (eq. 2.3 with eta folded into the rewards ``u``)."""
    index = [_index(model, f"{m}.reward") for m in model.module_names]
    if not model.estimate_eta:
        raise ValueError("derived_intervals needs a model with estimate_eta=True (scaled rewards)")
    if any(i is None for i in index):
        raise ValueError("derived_intervals needs every module's reward free")
    index = jnp.asarray(index)

    def derived(theta):
        u = theta[index]
        scale = jnp.abs(u).sum()
        return jnp.concatenate([u / scale, jnp.log(scale)[None]])

    return derived


def _wald(estimate: float, se: float, z: float, lo: float, hi: float) -> dict[str, float]:
    finite = bool(np.isfinite(se))
    return {
        "estimate": float(estimate),
        "low": float(max(estimate - z * se, lo)) if finite else float(lo),
        "high": float(min(estimate + z * se, hi)) if finite else float(hi),
        "se": float(se),
    }


def _check_derived(model, theta, hessian, at_bounds) -> tuple[np.ndarray, np.ndarray]:
    theta = model.check_theta(theta)
    d = theta.size
    hessian = np.asarray(hessian, dtype=np.float64)
    if hessian.shape != (d, d):
        raise ValueError(f"hessian must have shape {(d, d)}, got {hessian.shape}")
    unknown = [n for n in at_bounds if n not in model.parameter_names]
    if unknown:
        raise ValueError(
            f"at_bounds names unknown parameters {unknown}; the model has {model.parameter_names}"
        )
    return theta, hessian


def _weights_and_eta(model, value, se, z, undetermined: bool) -> dict:
    """Intervals of the weights (clipped to [-1, 1]) and of eta (on the log scale)."""
    determined = bool(np.isfinite(value[-1])) and not undetermined
    se = se if determined else np.full(se.size, np.inf)
    scale = float(np.exp(value[-1]))
    out = {
        f"{name}.weight": _wald(
            value[m] if np.isfinite(value[-1]) else float("nan"), se[m], z, -1.0, 1.0
        )
        for m, name in enumerate(model.module_names)
    }
    eta_hi = model.eta_max * len(model.modules)
    low, high = 0.0, eta_hi
    if np.isfinite(se[-1]):
        low, high = scale * np.exp(-z * se[-1]), min(scale * np.exp(z * se[-1]), eta_hi)
    out["eta"] = {"estimate": scale, "low": float(low), "high": float(high), "se": se[-1] * scale}
    return out


def _discount(model, module, theta, se, z, gradient, info_jj, at_bound) -> dict:
    """Interval of one discount: Wald, one-sided at a bound, or a point when it is fixed."""
    j = _index(model, f"{module.name}.discount")
    if j is None:
        g = float(module.fixed_discount)
        return {"estimate": g, "low": g, "high": g, "se": 0.0}
    lo, hi = (float(b) for b in model.bounds[j])
    if not at_bound:
        return _wald(theta[j], se, z, lo, hi)
    low, high = lo, hi
    if gradient is not None:
        low, high = one_sided_interval(
            (lo, hi), float(theta[j]), float(gradient[j]), float(info_jj[j]), z * z / 2
        )
    return {"estimate": float(theta[j]), "low": low, "high": high, "se": float("nan")}


def derived_intervals(
    model: ModularModel,
    theta: np.ndarray,
    hessian: np.ndarray,
    level: float = 0.95,
    gradient: np.ndarray | None = None,
    at_bounds: Sequence[str] = (),
) -> dict[str, dict[str, float]]:
    """Wald intervals of the weights, discounts and eta by the delta method (module docstring).

    Parameters at a bound (``at_bounds``, e.g. :meth:`FitResult.at_bounds`) are held there:
    the others' intervals are conditional on them (at a bound the log likelihood is not
    stationary and its Hessian can be indefinite in that direction), and a discount at a bound
    gets a one-sided interval from the local quadratic model of the log likelihood along it
    (``gradient`` and the Hessian's diagonal; the whole range without ``gradient``). A scaled
    reward at its bound ``+-eta_max`` means the likelihood still rises towards infinite scale:
    the bound, not the data, then sets ``sum |u|``, so the weights and eta get the whole range.

    Args:
        model: a model with ``estimate_eta=True`` whose free rewards are the scaled rewards ``u``.
        theta: the fitted parameter vector.
        hessian: ``[D, D]`` Hessian of the log likelihood (eq. 2.5) at ``theta``.
        level: coverage.
        gradient: ``[D]`` gradient of the log likelihood at ``theta`` (for bound parameters).
        at_bounds: names of the parameters at a bound.

    Returns:
        ``name -> {"estimate", "low", "high", "se"}`` for ``"<module>.weight"``,
        ``"<module>.discount"`` and ``"eta"``; ``se`` is ``inf`` where the information does not
        determine the quantity (the interval is then the whole range) and NaN for a one-sided
        interval at a bound.

    Raises:
        ValueError: the model does not estimate eta, or a module's reward is fixed.
    """
    derived = normalized_reward_map(model)
    theta, hessian = _check_derived(model, theta, hessian, at_bounds)
    free = np.array([n not in at_bounds for n in model.parameter_names])
    discounts = [_index(model, f"{m.name}.discount") for m in model.modules]
    columns = jnp.asarray([j for j in discounts if j is not None], dtype=jnp.int32)
    value, _, se = delta_covariance(
        lambda x: jnp.concatenate([derived(x), x[columns]]), theta, hessian, free
    )
    m = len(model.modules)
    z = z_value(level)
    reward_at_bound = any(f"{name}.reward" in at_bounds for name in model.module_names)
    out = _weights_and_eta(model, value[: m + 1], se[: m + 1], z, reward_at_bound)
    discount_se = iter(se[m + 1 :])
    for module, j in zip(model.modules, discounts, strict=True):
        key = f"{module.name}.discount"
        one = next(discount_se) if j is not None else 0.0
        out[key] = _discount(
            model, module, theta, one, z, gradient, -np.diag(hessian), key in at_bounds
        )
    return out


# ----- profile likelihood ----------------------------------------------------------------------


def _crossing(x0: float, y0: float, x1: float, y1: float, level: float) -> float:
    if y1 == y0:
        return x1
    return x0 + (level - y0) * (x1 - x0) / (y1 - y0)


@single_threaded_blas
def profile_likelihood(
    objective: Objective,
    theta: np.ndarray,
    index: int,
    grid: np.ndarray,
    max_iterations: int = 200,
) -> np.ndarray:
    """Profile of the objective over parameter ``index`` at the ``grid`` values.

    Each point maximises over the other parameters with L-BFGS-B, starting from the previous
    grid point's optimum (grid walked outwards from ``theta``).
    """
    model = objective.model
    bounds = model.bounds
    grid = np.asarray(grid, dtype=np.float64)
    out = np.full(grid.shape, -np.inf)
    centre = int(np.argmin(np.abs(grid - theta[index])))

    def cost(x):
        value, grad = objective.value_and_grad(x)
        return (-value, -grad) if np.isfinite(value) else (np.inf, np.zeros_like(x))

    for order in (range(centre, grid.size), range(centre - 1, -1, -1)):
        x = theta.copy()
        for g in order:
            b = [tuple(bb) for bb in bounds]
            b[index] = (grid[g], grid[g])
            x[index] = grid[g]
            res = minimize(
                cost, x, jac=True, method="L-BFGS-B", bounds=b, options={"maxiter": max_iterations}
            )
            x = np.clip(res.x, bounds[:, 0], bounds[:, 1])
            out[g] = -res.fun
    return out


def profile_intervals(
    objective: Objective,
    theta: np.ndarray,
    names: list[str] | None = None,
    level: float = 0.95,
    n_grid: int = 21,
) -> tuple[dict[str, tuple[float, float]], dict[str, dict]]:
    """Profile-likelihood intervals (module docstring) and the profiles behind them.

    Returns:
        ``intervals`` name -> (low, high), and ``profiles`` name -> {"grid", "profile"}.
    """
    model = objective.model
    bounds = model.bounds
    all_names = model.parameter_names
    names = list(all_names) if names is None else names
    unknown = [n for n in names if n not in all_names]
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; the model has {all_names}")
    drop = chi2.ppf(level, 1) / 2.0
    intervals, profiles = {}, {}
    for name in names:
        j = all_names.index(name)
        grid = np.unique(np.append(np.linspace(bounds[j, 0], bounds[j, 1], n_grid), theta[j]))
        prof = profile_likelihood(objective, theta, j, grid)
        best = max(prof.max(), objective.penalized(theta))
        inside = prof >= best - drop
        idx = np.flatnonzero(inside)
        lo_i, hi_i = idx.min(), idx.max()
        threshold = best - drop
        lo = (
            grid[lo_i]
            if lo_i == 0
            else _crossing(grid[lo_i - 1], prof[lo_i - 1], grid[lo_i], prof[lo_i], threshold)
        )
        hi = (
            grid[hi_i]
            if hi_i == grid.size - 1
            else _crossing(grid[hi_i], prof[hi_i], grid[hi_i + 1], prof[hi_i + 1], threshold)
        )
        intervals[name] = (float(lo), float(hi))
        profiles[name] = {"grid": grid.tolist(), "profile": prof.tolist()}
    return intervals, profiles


def intervals_at(
    model: ModularModel,
    theta: np.ndarray,
    objective: Objective,
    level: float = 0.95,
    at_bounds=(),
) -> dict:
    """:func:`derived_intervals` at ``theta`` with the Hessian and gradient of ``objective``;
    the parameters named in ``at_bounds`` are held at their bound."""
    _, gradient = objective.value_and_grad(theta)
    return derived_intervals(
        model,
        theta,
        objective.hessian(theta),
        level,
        gradient=np.asarray(gradient),
        at_bounds=at_bounds,
    )


def fit_intervals(result, demos, level: float = 0.95, objective: Objective | None = None) -> dict:
    """:func:`derived_intervals` at a fit: the weights, discounts and eta of ``result``
    (a :class:`pmirl.fitting.FitResult` of a scaled-reward model) on the decisions ``demos``.

    The Hessian and gradient are those of ``objective`` (default: the plain log likelihood of
    eq. 2.5 on ``demos``); the parameters the fit left at a bound are held there.
    """
    objective = objective or Objective(result.model, demos)
    return intervals_at(result.model, result.params, objective, level, result.at_bounds())
