"""Warm start of NUTS: initial points and an initial mass matrix from a Laplace approximation.

NUTS spends most of an unprepared warm-up far from the posterior with an identity mass matrix,
while the posterior's scales differ by a factor of ~100 (a subject's scaled rewards are pinned
to ~1% of their unit, the logit discounts vary by ~1) and a reward and its discount are
correlated (``r gamma^d``). Measured on task 4 of the walking data (one chain, 300 warm-up):
from ``init_to_uniform`` the warm-up trees average 141 leapfrog steps (182 in the first 50
iterations); warm-started, 86 (56).

The start is built from the subjects' modes under their own priors (the ``"independent"``
variant: separable, well posed; the hierarchical mode itself is degenerate, ``tau -> 0`` with
every centred ``x_s = mu``):

1. ``x_s``: the independent posterior mode of every subject (L-BFGS on the NumPyro potential,
   whose likelihood is pmirl's eq. 2.5 objective), and its Hessian blocks ``H_s`` (``D``
   Hessian-vector products: the potential is separable over subjects, so one product with a
   direction replicated over subjects yields a column of every block at once);
2. population values: ``mu[g]`` the mean of the group's ``x_s``, ``tau`` the pooled
   within-group sd (floored), ``z_s = (x_s - mu) / tau`` for the non-centred parameters;
3. the inverse mass matrix in NumPyro's unconstrained space (sites in sorted order, ``tau`` on
   the log scale): per subject the conditional posterior covariance
   ``(H_s - prior precision + diag(1 / tau^2))^-1`` mapped to ``(x_c, z)``, ``tau^2 / n_g`` for
   ``mu``, ``1 / (2 (S - G))`` for ``log tau``;
4. one start per chain: the centre plus a draw from that Gaussian (seeded), so the chains start
   dispersed over the posterior's bulk (R-hat needs dispersed starts).

Sampling itself is untouched: the warm start only decides where NUTS begins and the mass matrix
of its first adaptation window, the posterior is the model's.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.population.model import PopulationModel

TAU_FLOOR = 0.05
"""Smallest start of a between-subject sd, as a fraction of its prior scale."""


class WarmStart(NamedTuple):
    """Per-chain initial points (unconstrained, leading chain axis), the inverse mass matrix
    (NumPyro's structured form: ``{tuple of site names: matrix}``), and the subjects' modes
    ``[S, D]`` and Hessians ``[S, D, D]`` they were built from."""

    params: dict
    inverse_mass_matrix: dict
    subject_modes: np.ndarray
    subject_hessians: np.ndarray


def _potential(pm: PopulationModel, stacked):
    from numpyro.infer.util import potential_energy

    def energy(params: dict):
        return potential_energy(pm, (stacked,), {}, params)

    return energy


def subject_modes(pm: PopulationModel, stacked, max_iterations: int = 500):
    """Posterior modes ``[S, D]`` of the independent variant and their Hessians ``[S, D, D]``.

    Args:
        pm: any variant of the population model (its parameterisation, priors and spec).
        stacked: the subjects' objective data (its weights hold decisions out).
        max_iterations: L-BFGS iterations.
    """
    from scipy.optimize import minimize

    independent = dataclasses.replace(pm, variant="independent")
    s, d = pm.n_subjects, len(pm.parameterisation.names)
    energy = _potential(independent, stacked)

    def flat_energy(f):
        return energy({"x": f.reshape(s, d)})

    value_and_grad = jax.jit(jax.value_and_grad(flat_energy))

    def fun(f):
        value, grad = value_and_grad(jnp.asarray(f))
        return float(value), np.asarray(grad, dtype=np.float64)

    options = {"maxiter": max_iterations, "ftol": 1e-13, "gtol": 1e-7}
    res = minimize(fun, np.zeros(s * d), jac=True, method="L-BFGS-B", options=options)
    mode = jnp.asarray(res.x)
    grad = jax.grad(flat_energy)

    @jax.jit
    def column(direction):
        return jax.jvp(grad, (mode,), (direction,))[1]

    columns = [np.asarray(column(jnp.tile(jnp.eye(d)[j], s))).reshape(s, d) for j in range(d)]
    hessians = np.stack(columns, axis=-1)  # [S, D (row), D (column j)]
    hessians = 0.5 * (hessians + np.swapaxes(hessians, -1, -2))
    return res.x.reshape(s, d), hessians


def _covariance(precision: np.ndarray, floor: float = 1e-6) -> np.ndarray:
    """The inverse of a symmetric precision matrix, eigenvalues floored (positive definite)."""
    w, v = np.linalg.eigh(precision)
    w = np.maximum(w, floor * max(w.max(), 1.0))
    return (v / w) @ v.T


def population_start(pm: PopulationModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mu [G, D]`` (group means of ``x``) and ``tau [D]`` (pooled within-group sd, floored)."""
    groups = np.asarray(pm.group_of_subject)
    _, _, tau_scale = pm.parameterisation.prior_loc_scale()
    mu = np.stack([x[groups == g].mean(axis=0) for g in range(pm.n_groups)])
    dof = pm.n_subjects - pm.n_groups
    if dof > 0:
        tau = np.sqrt(((x - mu[groups]) ** 2).sum(axis=0) / dof)
    else:
        tau = 0.5 * tau_scale
    return mu, np.maximum(tau, TAU_FLOOR * tau_scale)


def _subject_covariances(pm: PopulationModel, hessians: np.ndarray, tau) -> np.ndarray:
    """``[S, D, D]`` covariances of the subjects' ``x`` given the population values."""
    _, scale, _ = pm.parameterisation.prior_loc_scale()
    likelihood = hessians - np.diag(1.0 / scale**2)
    if pm.variant == "independent":
        return np.stack([_covariance(h) for h in hessians])
    return np.stack([_covariance(h + np.diag(1.0 / tau**2)) for h in likelihood])


def centre_and_blocks(pm: PopulationModel, x: np.ndarray, hessians: np.ndarray):
    """The unconstrained centre (site -> array) and the covariance blocks of the warm start.

    Returns:
        ``centre`` (site -> unconstrained array) and ``blocks``: a list of
        ``(site_i, index_i, site_j, index_j, value)`` covariance entries (flat indices within
        each site's array).
    """
    if pm.variant == "independent":
        covs = _subject_covariances(pm, hessians, None)
        blocks = [("x", s, covs[s]) for s in range(pm.n_subjects)]
        return {"x": x}, _subject_blocks(blocks, x.shape[1])
    mu, tau = population_start(pm, x)
    groups = np.asarray(pm.group_of_subject)
    sizes = np.bincount(groups, minlength=pm.n_groups)
    if pm.variant == "pooled":
        return {"mu": mu}, _pooled_blocks(pm, hessians, groups)
    mask = pm.centred_mask()
    centre = {"mu": mu, "tau": np.log(tau)}
    if mask.any():
        centre["x_c"] = x[:, mask]
    if (~mask).any():
        centre["z"] = (x[:, ~mask] - mu[groups][:, ~mask]) / tau[~mask]
    covs = _subject_covariances(pm, hessians, tau)
    factor = np.where(mask, 1.0, 1.0 / tau)
    entries = []
    d = x.shape[1]
    for g in range(pm.n_groups):
        for j in range(d):
            entries.append(("mu", g * d + j, "mu", g * d + j, tau[j] ** 2 / sizes[g]))
    for j in range(d):
        entries.append(("tau", j, "tau", j, 1.0 / (2.0 * max(pm.n_subjects - pm.n_groups, 1))))
    rank = [int(np.cumsum(mask == mask[j])[j] - 1) for j in range(d)]
    where = {j: ("x_c" if mask[j] else "z", rank[j]) for j in range(d)}
    width = {"x_c": int(mask.sum()), "z": int((~mask).sum())}
    for s, cov in enumerate(covs):
        scaled = cov * factor[:, None] * factor[None, :]
        for i in range(d):
            for j in range(d):
                (si, ci), (sj, cj) = where[i], where[j]
                entries.append((si, s * width[si] + ci, sj, s * width[sj] + cj, scaled[i, j]))
    return centre, entries


def _subject_blocks(blocks, d: int):
    entries = []
    for site, s, cov in blocks:
        for i in range(d):
            for j in range(d):
                entries.append((site, s * d + i, site, s * d + j, cov[i, j]))
    return entries


def _pooled_blocks(pm: PopulationModel, hessians: np.ndarray, groups: np.ndarray):
    _, scale, _ = pm.parameterisation.prior_loc_scale()
    likelihood = hessians - np.diag(1.0 / scale**2)
    blocks = []
    for g in range(pm.n_groups):
        precision = likelihood[groups == g].sum(axis=0) + np.diag(1.0 / scale**2)
        blocks.append(("mu", g, _covariance(precision)))
    return _subject_blocks(blocks, hessians.shape[-1])


def assemble(centre: dict, entries) -> tuple[np.ndarray, np.ndarray, object]:
    """Flat centre, dense covariance (sites in NumPyro's sorted order) and the unravel map."""
    from jax.flatten_util import ravel_pytree

    flat, unravel = ravel_pytree({k: jnp.asarray(v, dtype=jnp.float64) for k, v in centre.items()})
    offsets, start = {}, 0
    for site in sorted(centre):
        offsets[site] = start
        start += int(np.size(centre[site]))
    cov = np.zeros((start, start))
    for si, i, sj, j, value in entries:
        cov[offsets[si] + i, offsets[sj] + j] = value
    return np.asarray(flat), cov, unravel


def warm_start(pm: PopulationModel, stacked, chains: int, seed: int, spread: float = 1.0):
    """The :class:`WarmStart` of ``chains`` chains (module docstring).

    Args:
        pm: the population model to sample.
        stacked: the subjects' objective data.
        chains: number of chains.
        seed: seed of the starts' dispersion.
        spread: scale of the starts' dispersion around the centre (in posterior sds).
    """
    x, hessians = subject_modes(pm, stacked)
    centre, entries = centre_and_blocks(pm, x, hessians)
    flat, cov, unravel = assemble(centre, entries)
    cov = 0.5 * (cov + cov.T)
    chol = np.linalg.cholesky(cov + 1e-12 * np.eye(cov.shape[0]))
    noise = np.random.default_rng(seed).standard_normal((chains, flat.size))
    starts = flat + spread * noise @ chol.T
    params = jax.vmap(unravel)(jnp.asarray(starts))
    return WarmStart(params, {tuple(sorted(centre)): jnp.asarray(cov)}, x, hessians)
