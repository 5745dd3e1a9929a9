"""The log likelihood of the navigation model over its reward weights, discounts fixed
(thesis Figure 4.6, section 4.2).

With the discounts held at a pooled fit's values the log likelihood (eq. 2.5) is evaluated on
a grid of *weights* (normalised rewards, ``|w_T| + |w_O| + |w_P| = 1``; x the target weight,
y the obstacle weight's magnitude, the path weight the rest): with eta profiled out (a
safeguarded Newton iteration on the closed-form derivatives along the ray ``eta -> eta * w``:
Q is linear in the rewards, so ``d log L / d eta = sum_t (q_t[a_t] - E_p q_t)`` and
``d2 = -sum_t Var_p q_t <= 0``) or at the fit's eta. Concavity (the thesis: "with the discount
factors fixed, the solution space is convex") is checked on the grid (second differences) and
by the Hessian's eigenvalues at random points, with the discounts fixed and free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.fitting import FitResult
from pmirl.fitting.intervals import delta_covariance
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.fit import (
    MODULE_NAMES,
    ScaledFit,
    fit_decisions,
    q_values,
)
from pmirl.objective import Objective

REGIONS = ("triangle", "diamond")


# ----- the grid --------------------------------------------------------------------------------


def weight_grid(step: float, region: str = "triangle") -> dict[str, np.ndarray]:
    """The grid of weights (module docstring), on an integer lattice so points are exact.

    Returns:
        ``{"i", "j"}`` lattice indices ``[P]`` (``x = i * step``, ``y = j * step``), ``"x"``,
        ``"y"`` and ``"weights"`` ``[P, 3]`` in ``[target, obstacle, path]`` order.
    """
    if region not in REGIONS:
        raise ValueError(f"region must be one of {REGIONS}, got {region!r}")
    n = round(1.0 / step)
    low = 0 if region == "triangle" else -n
    i, j = np.meshgrid(np.arange(low, n + 1), np.arange(low, n + 1), indexing="ij")
    keep = np.abs(i) + np.abs(j) <= n
    i, j = i[keep], j[keep]
    x, y = i / n, j / n
    path = (n - np.abs(i) - np.abs(j)) / n
    return {"i": i, "j": j, "x": x, "y": y, "weights": np.stack([x, -y, path], axis=1)}


def weights_to_axes(weights) -> tuple[float, float]:
    """The plot position ``(w_T, -w_O)`` of a weight vector ``[target, obstacle, path]``."""
    w = np.asarray(weights, dtype=np.float64)
    return float(w[0]), float(-w[1])


def fixed_discount_model(discounts, eta_max: float) -> ModularModel:
    """The navigation modules with discounts held at ``discounts``; the free parameters are the
    scaled rewards ``u = eta * w`` (``estimate_eta=True``), bounded by ``eta_max``."""
    modules = tuple(
        Module(name, fixed_discount=float(g))
        for name, g in zip(MODULE_NAMES, discounts, strict=True)
    )
    return ModularModel(modules, estimate_eta=True, eta_max=float(eta_max))


def module_values(model: ModularModel, demos) -> np.ndarray:
    """``phi [N, A, M]``: module ``m``'s Q with unit reward, so that ``Q = phi @ u`` (eq. 2.1)."""
    eye = np.eye(len(model.modules))
    return np.stack([q_values(model, eye[m], demos) for m in range(eye.shape[0])], axis=-1)


def ray_derivatives(
    phi: np.ndarray, actions: np.ndarray, weights: np.ndarray, eta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log likelihood (eq. 2.5) of the rewards ``eta * w`` and its first two derivatives in eta.

    Args:
        phi: ``[N, A, M]`` module values (:func:`module_values`).
        actions: ``[N]`` the chosen actions.
        weights: ``[P, M]`` weight vectors.
        eta: ``[P]`` confidences.

    Returns:
        ``(ll, d1, d2)``, each ``[P]``: ``sum_t eta q_t[a_t] - logsumexp(eta q_t)``,
        ``sum_t q_t[a_t] - E_p q_t`` and ``-sum_t Var_p q_t``, with ``q_t = phi_t @ w``.

    Computed by one compiled JAX function (:func:`_ray`, fused: no ``[P, N, A]`` array is
    kept; with NumPy each of a dozen such temporaries of a 128-vector chunk on a 22-subject
    task took 200 MB, and the figure was 24 times slower), over blocks of
    :data:`RAY_BLOCK` decisions at a time, the decisions on the last (contiguous) axis
    (``[M, A, B]``): the sums over the 7 actions are then element-wise operations on
    vectors of decisions. On 256 vectors x 13,755 decisions this took 140 to 170 ms against
    250 to 350 ms for the decisions-first layout (``[B, A, M]``, reductions over a 7-long
    innermost axis), the sums equal to 1e-15 relative (2026-12-17). The vectors are padded
    to a power of two (at least 8), so a task compiles a handful of shapes.
    """
    weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    eta = np.broadcast_to(np.asarray(eta, dtype=np.float64), (weights.shape[0],))
    size = weights.shape[0]
    padded = max(8, 1 << (size - 1).bit_length()) if size else 0
    rows = np.minimum(np.arange(padded), max(size - 1, 0))  # padding repeats the last vector
    out = _ray(
        jnp.asarray(phi, dtype=jnp.float64),
        jnp.asarray(actions),
        jnp.asarray(weights[rows]),
        jnp.asarray(eta[rows]),
    )
    return tuple(np.asarray(o)[:size] for o in out)  # type: ignore[return-value]


RAY_BLOCK = 512
"""Decisions per block of :func:`_ray` (64 to 512 were within 20% of each other, 2048 twice
as slow: the block's ``[P, A, B]`` temporaries must stay in the cache)."""


def _ray_terms(phi, chosen_phi, weights, eta, mask):
    """The three sums of :func:`ray_derivatives` over one block: ``phi [M, A, B]``, the chosen
    actions' ``chosen_phi [M, B]``, ``mask [B]`` (real decisions). One exponential per
    action: the policy is ``e / sum e`` with ``e = exp(z - max z)``."""
    q = (weights[:, :, None, None] * phi[None]).sum(axis=1)  # [P, A, B], fused
    z = eta[:, None, None] * q
    top = z.max(axis=1, keepdims=True)
    e = jnp.exp(z - top)
    total = e.sum(axis=1)
    lse = jnp.log(total) + top[:, 0]
    chosen = weights @ chosen_phi  # [P, B]
    mean = (e * q).sum(axis=1) / total
    var = (e * (q - mean[:, None]) ** 2).sum(axis=1) / total
    return (
        ((eta[:, None] * chosen - lse) * mask).sum(axis=1),
        ((chosen - mean) * mask).sum(axis=1),
        -(var * mask).sum(axis=1),
    )


@jax.jit
def _ray(phi, actions, weights, eta):
    """:func:`ray_derivatives` of ``weights [P, M]`` and ``eta [P]`` (no padding of the
    vectors): the decisions padded to whole blocks (masked), laid out ``[block, M, A, B]``
    and summed block by block."""
    n, _, m = phi.shape
    blocks = max(1, -(-n // RAY_BLOCK))
    pad = blocks * RAY_BLOCK - n
    mask = jnp.concatenate([jnp.ones(n), jnp.zeros(pad)]).reshape(blocks, RAY_BLOCK)
    chosen = jnp.take_along_axis(phi, actions[:, None, None], axis=1)[:, 0]  # [N, M]
    phi = jnp.concatenate([phi, jnp.zeros((pad, *phi.shape[1:]))])
    chosen = jnp.concatenate([chosen, jnp.zeros((pad, m))])
    phi = phi.reshape(blocks, RAY_BLOCK, *phi.shape[1:]).transpose(0, 3, 2, 1)
    chosen = chosen.reshape(blocks, RAY_BLOCK, m).transpose(0, 2, 1)

    def step(total, block):
        sums = _ray_terms(block[0], block[1], weights, eta, block[2])
        return tuple(t + b for t, b in zip(total, sums, strict=True)), None

    zero = jnp.zeros(weights.shape[0])
    total, _ = jax.lax.scan(step, (zero, zero, zero), (phi, chosen, mask))
    return total


def profile_eta(
    phi: np.ndarray,
    actions: np.ndarray,
    weights: np.ndarray,
    upper: np.ndarray,
    start: np.ndarray | None = None,
    tol: float = 1e-8,
    max_iterations: int = 60,
) -> tuple[np.ndarray, np.ndarray]:
    """The eta in ``[0, upper]`` maximising eq. 2.5 along each ray ``eta * w`` (concave in eta).

    Safeguarded Newton: the bracket ``[lo, hi]`` shrinks with the sign of the derivative; a
    Newton step that leaves it is replaced by the false-position point of the bracket (the
    root of the derivative's secant through both ends; bisection while the derivative at
    ``hi`` is not known yet), one beyond ``upper`` by ``upper`` itself (where the search stops
    if the likelihood still rises). ``eta = 0`` when the likelihood falls from the start (the
    direction predicts worse than uniform choice). Newton from one side of the optimum often
    lands just beyond the other end of the bracket; bisection from there needed ~25 halvings
    to the tolerance, the false position lands next to the optimum.

    Returns:
        ``(eta, ll)``, each ``[P]``.
    """
    weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    size = weights.shape[0]
    upper = np.broadcast_to(np.asarray(upper, dtype=np.float64), (size,)).copy()
    # At eta = 0 the policy is uniform: d1 = sum_t (phi_t[a_t] - mean_a phi_t) @ w, linear in w
    n = phi.shape[0]
    d1_zero = weights @ (phi[np.arange(n), actions] - phi.mean(axis=1)).sum(axis=0)
    lo, hi = np.zeros(size), upper.copy()
    d1_lo, d1_hi = d1_zero.copy(), np.full(size, np.nan)  # the derivative at lo and at hi
    eta = 0.5 * upper if start is None else np.clip(np.asarray(start, float), 0.0, upper)
    done = d1_zero <= 0
    eta[done] = 0.0
    for _ in range(max_iterations):
        live = np.flatnonzero(~done)
        if live.size == 0:
            break
        e = eta[live]
        _, d1, d2 = ray_derivatives(phi, actions, weights[live], e)
        rises, falls = d1 > 0, d1 < 0
        lo_l, hi_l = np.where(rises, e, lo[live]), np.where(falls, e, hi[live])
        f_lo, f_hi = np.where(rises, d1, d1_lo[live]), np.where(falls, d1, d1_hi[live])
        at_top = (e >= upper[live]) & (d1 >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(d2 < 0, e - d1 / d2, np.inf)
            secant = lo_l - f_lo * (hi_l - lo_l) / (f_hi - f_lo)
        new = np.where((new >= upper[live]) & rises, upper[live], new)
        outside = ~((new > lo_l) & (new < hi_l)) & ~(new == upper[live])
        # the secant is inside the bracket (f_lo > 0 > f_hi) up to rounding: at an end when
        # the optimum is that close to it (then Newton from there finishes)
        secant = np.clip(secant, lo_l, hi_l)
        known = np.isfinite(f_hi) & np.isfinite(secant)
        new = np.where(outside, np.where(known, secant, 0.5 * (lo_l + hi_l)), new)
        step = np.abs(new - e) <= tol * (1.0 + e)
        narrow = hi_l - lo_l <= tol * (1.0 + e)
        finished = at_top | step | narrow
        new = np.where(at_top, upper[live], new)
        eta[live], lo[live], hi[live] = new, lo_l, hi_l
        d1_lo[live], d1_hi[live] = f_lo, f_hi
        done[live[finished]] = True
    ll, _, _ = ray_derivatives(phi, actions, weights, eta)
    return eta, ll


def batched_log_likelihood(objective: Objective, thetas: np.ndarray, chunk: int) -> np.ndarray:
    """Eq. 2.5 at every row of ``thetas`` with :meth:`Objective.batch`, ``chunk`` rows a call."""
    thetas = np.atleast_2d(thetas)
    out = np.empty(thetas.shape[0])
    for start in range(0, thetas.shape[0], chunk):
        ll, _ = objective.batch(thetas[start : start + chunk])
        out[start : start + chunk] = ll
    return out


def plane_covariance(objective: Objective, rewards: np.ndarray) -> np.ndarray:
    """``[2, 2]`` covariance of the plotted point ``(w_T, -w_O)`` at the scaled rewards ``u``,
    discounts fixed: the inverse observed information of ``u`` mapped through the Jacobian of
    ``w = u / sum |u|`` (delta method). Infinite where the information is singular."""
    u = np.asarray(rewards, dtype=np.float64)
    _, cov, se = delta_covariance(
        lambda x: jnp.stack([x[0], -x[1]]) / jnp.abs(x).sum(), u, objective.hessian(u)
    )
    return cov if np.isfinite(se).all() else np.full((2, 2), np.inf)


# ----- concavity -------------------------------------------------------------------------------


def second_differences(grid: dict, values: np.ndarray) -> np.ndarray:
    """Second differences ``f(p + e) + f(p - e) - 2 f(p)`` along the lattice directions
    (1, 0), (0, 1) and (1, -1), for triples inside one sign quadrant (where the map from the
    plotted axes to the weights is affine). All ``<= 0`` (up to rounding) for a concave
    surface."""
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(grid["i"], grid["j"], strict=True))}
    out = []
    for k, (a, b) in enumerate(zip(grid["i"], grid["j"], strict=True)):
        for da, db in ((1, 0), (0, 1), (1, -1)):
            plus, minus = (a + da, b + db), (a - da, b - db)
            if plus not in index or minus not in index:
                continue
            if not _same_quadrant((a, b), plus, minus):
                continue
            out.append(values[index[plus]] + values[index[minus]] - 2.0 * values[k])
    return np.asarray(out)


def _same_quadrant(*points) -> bool:
    sx = {np.sign(p[0]) for p in points} - {0}
    sy = {np.sign(p[1]) for p in points} - {0}
    return len(sx) <= 1 and len(sy) <= 1


def concavity_report(
    grid: dict,
    surfaces: dict[str, np.ndarray],
    fixed_objective: Objective,
    full_objective,
    fit: FitResult,
    n_points: int,
    seed: int,
) -> dict:
    """The three concavity checks of the module docstring, as numbers."""
    out = {}
    for name, values in surfaces.items():
        second = second_differences(grid, values)
        scale = max(float(np.abs(values).max()), 1.0)
        tol = 1e-9 * scale
        out[f"grid_{name}"] = {
            "n_triples": int(second.size),
            "n_positive": int((second > tol).sum()),
            "max_second_difference": float(second.max()) if second.size else None,
            "tolerance": tol,
        }
    rng = np.random.default_rng(seed)
    eta = max(fit.eta, 1.0)
    sign = np.array([1.0, -1.0, 1.0])
    fixed_max, full_pos, full_max = [], 0, []
    bounds = full_objective.model.bounds
    names = full_objective.model.parameter_names
    for _ in range(n_points):
        w = sign * rng.dirichlet(np.ones(3))
        u = w * eta * rng.uniform(0.2, 2.0)
        eig = np.linalg.eigvalsh(fixed_objective.hessian(u))
        fixed_max.append(float(eig.max() / max(abs(eig.min()), 1e-300)))
        theta = np.empty(len(names))
        for k, name in enumerate(names):
            module = MODULE_NAMES.index(name.split(".")[0])
            if name.endswith(".reward"):
                theta[k] = u[module]
            else:
                theta[k] = rng.uniform(*bounds[k])
        eig_full = np.linalg.eigvalsh(full_objective.hessian(theta))
        rel = float(eig_full.max() / max(abs(eig_full.min()), 1e-300))
        full_max.append(rel)
        full_pos += int(rel > 1e-9)
    out["hessian_rewards"] = {
        "n_points": n_points,
        "max_relative_eigenvalue": max(fixed_max) if fixed_max else None,
        "n_not_concave": int(sum(v > 1e-9 for v in fixed_max)),
    }
    out["hessian_rewards_and_discounts"] = {
        "n_points": n_points,
        "n_not_concave": full_pos,
        "max_relative_eigenvalue": max(full_max) if full_max else None,
    }
    return out


# ----- one task --------------------------------------------------------------------------------


def _optimum(grid: dict, values: np.ndarray, eta: np.ndarray | None = None) -> dict:
    k = int(np.argmax(values))
    out = {
        "weights": grid["weights"][k].tolist(),
        "x": float(grid["x"][k]),
        "y": float(grid["y"][k]),
        "log_likelihood": float(values[k]),
    }
    if eta is not None:
        out["eta"] = float(eta[k])
    return out


@dataclass
class SurfaceSettings(ScaledFit):
    """How a likelihood surface is computed (:func:`task_surface`).

    Attributes (after those of the pooled fit, :class:`pmirl.navigation.fit.ScaledFit`:
    ``eta_max``, ``discount_bounds``, ``method``, ``n_starts``):
        grid_step: spacing of the weight grid (1/n).
        region: ``"triangle"`` (thesis signs) or ``"diamond"``.
        chunk: parameter vectors per batched call.
        n_concavity_points: random points of the Hessian checks.
    """

    grid_step: float = 0.02
    region: str = "triangle"
    chunk: int = 128
    n_concavity_points: int = 20


def _profile(objective, phi, actions, w, eta_start: float, settings: SurfaceSettings):
    """Per weight vector: the profile eta, its log likelihood (Newton and batched)."""
    upper = settings.eta_max / np.abs(w).max(axis=1)
    eta_hat = np.empty(w.shape[0])
    ll_newton = np.empty(w.shape[0])
    for start in range(0, w.shape[0], settings.chunk):
        part = slice(start, start + settings.chunk)
        eta_hat[part], ll_newton[part] = profile_eta(
            phi, actions, w[part], upper[part], start=np.full(w[part].shape[0], eta_start)
        )
    ll_profile = batched_log_likelihood(objective, eta_hat[:, None] * w, settings.chunk)
    return eta_hat, ll_newton, ll_profile, upper


def _fit_entry(fit: FitResult, objective: Objective, region: str) -> dict:
    weights, eta = fit.normalized_rewards, fit.eta
    x, y = weights_to_axes(weights)
    cov = plane_covariance(objective, eta * weights)
    return {
        "weights": weights.tolist(),
        "discounts": fit.discounts.tolist(),
        "eta": eta,
        "log_likelihood": fit.log_likelihood,
        "log_likelihood_discounts_fixed": float(objective.log_likelihood(eta * weights)),
        "x": x,
        "y": y,
        "inside_region": bool((x >= -1e-12 and y >= -1e-12) if region == "triangle" else True),
        "plane_covariance": cov.tolist(),
        "plane_se": np.sqrt(np.diag(cov)).tolist(),
        "at_bounds": fit.at_bounds(),
        "converged": fit.converged,
        "params": fit.parameters,
    }


def _compared(best: dict, fit: dict) -> dict:
    return {
        **best,
        "distance_to_fit": float(np.hypot(best["x"] - fit["x"], best["y"] - fit["y"])),
        "ll_minus_fit": best["log_likelihood"] - fit["log_likelihood"],
    }


def task_surface(data, settings: SurfaceSettings, seed: int = 0) -> dict:
    """Fit one task's pooled decisions, then evaluate both surfaces on the weight grid.

    Returns:
        A dict with ``fit`` (the pooled fit's weights, discounts, eta, log likelihood, bounds
        hit), ``grid`` (the lattice), ``ll_profile``, ``eta_profile``, ``ll_fixed_eta``
        (``[P]`` each), the optima, their distance to the fitted optimum, the consistency of the
        batched objective with the Newton profile, and ``concavity``.
    """
    model = settings.model()
    fit = fit_decisions(data, model, settings.fit_settings(seed))
    fixed = fixed_discount_model(fit.discounts, settings.eta_max)
    demos = data.demos
    objective = Objective(fixed, demos)
    grid = weight_grid(settings.grid_step, settings.region)
    w = grid["weights"]
    eta_start = min(fit.eta, settings.eta_max)
    eta_hat, ll_newton, ll_profile, upper = _profile(
        objective, module_values(fixed, demos), demos.actions, w, eta_start, settings
    )
    ll_fixed = batched_log_likelihood(objective, fit.eta * w, settings.chunk)
    entry = _fit_entry(fit, objective, settings.region)
    surfaces = {"profile": ll_profile, "fixed_eta": ll_fixed}
    concavity = concavity_report(
        grid, surfaces, objective, Objective(model, demos), fit, settings.n_concavity_points, seed
    )
    return {
        "n_decisions": len(demos),
        "fit": entry,
        "grid": grid,
        "ll_profile": ll_profile,
        "eta_profile": eta_hat,
        "ll_fixed_eta": ll_fixed,
        "optimum_profile": _compared(_optimum(grid, ll_profile, eta_hat), entry),
        "optimum_fixed_eta": _compared(_optimum(grid, ll_fixed), entry),
        "eta_profile_at_upper_bound": int((eta_hat >= upper * (1 - 1e-9)).sum()),
        "batch_vs_newton_max_abs_diff": float(np.abs(ll_profile - ll_newton).max()),
        "concavity": concavity,
    }


def _trials_surface(unit: tuple, seed: int) -> dict:
    """One task's surface from its trials: a work unit of :func:`task_surfaces` (seeded by the
    unit's own seed, the same for every task, not ``seed``)."""
    trials, navigation, settings, surface_seed = unit
    data, report = decisions(trials, navigation)
    result = task_surface(data, settings, seed=surface_seed)
    result["n_trials"] = len(trials)
    result["decisions_report"] = report["total"]
    return result


def task_surfaces(
    by_task: dict[int, list],
    navigation: NavigationConfig,
    settings: SurfaceSettings,
    seed: int = 0,
    advance=None,
) -> dict[int, dict]:
    """:func:`task_surface` of each task's trials (with ``n_trials`` and the
    ``decisions_report``), each task a work unit: on the cluster of an enclosing
    :func:`pmirl.parallel.cluster` block, else in threads of this process
    (:func:`pmirl.parallel.map_units` with ``threads``: the fits and the grid's large NumPy
    and XLA operations run without Python's lock; every task is seeded by ``seed`` alone, so
    the results are the same in any number of threads).

    Args:
        by_task: task -> its trials.
        navigation: how trajectories become decisions.
        settings: the surface's settings.
        seed: the seed of every task's fit and checks.
        advance: called once per finished task.
    """
    from pmirl.fitting.pool import thread_safe
    from pmirl.parallel import map_units

    units = {task: (trials, navigation, settings, seed) for task, trials in by_task.items()}
    threads = None if thread_safe(settings.method) else 1
    return map_units(_trials_surface, units, advance=advance, threads=threads)
