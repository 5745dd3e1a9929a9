"""The objective: softmax log likelihood of expert actions (thesis eq. 2.5, 2.6) and L1 (eq. 2.7).

``log L(theta) = sum_t [eta * Q(s_t, a_t) - logsumexp_b eta * Q(s_t, b)]``, in float64 with
log-sum-exp, the same eta in numerator and normaliser. The penalised objective of eq. 2.7
subtracts ``lambda * sum_m |r_m|``.

:class:`Objective` binds a model to a data set once (geometry already in the features) and
exposes jit-compiled, pure functions of ``theta``: single, batched over a population ``[P, D]``,
gradient and Hessian. Data arrays are passed as jit arguments, never baked in as constants, so
one compilation serves every data set of the same (padded) shape and model.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.features import Demonstrations
from pmirl.model import ModularModel, q_from_arrays


def softmax_log_likelihood(q, actions, eta, weights=None):
    """Per-decision log likelihood ``eta*Q[a_t] - logsumexp(eta*Q)`` (thesis eq. 2.5)."""
    z = eta * q
    chosen = jnp.take_along_axis(z, actions[:, None], axis=1)[:, 0]
    ll = chosen - jax.scipy.special.logsumexp(z, axis=1)
    return ll if weights is None else ll * weights


def l1_penalty(rewards, weight):
    """The L1 term of thesis eq. 2.7, ``lambda * ||r||_1``."""
    return weight * jnp.sum(jnp.abs(rewards))


LIKELIHOODS = ("honest", "thesis")
"""Likelihood conventions: ``"honest"``, eq. 2.5 of ``theta`` as it is; ``"thesis"``, eq. 2.5 of the
normalised rewards at eta = 1 (how the thesis's Table 4.2 log likelihoods appear to be computed:
Q differences between actions are then a fraction of a unit, and every agent looks nearly
random). Maximising the thesis convention makes the rewards' scale irrelevant."""


class _Spec(NamedTuple):
    """The static (hashable) part of an objective: the model and the likelihood convention."""

    model: ModularModel
    likelihood: str


def _total(spec: _Spec, theta, distance, present, module_of, actions, weights, l1):
    rewards, discounts, radii, eta = spec.model.unpack(theta)
    scaled = rewards
    if spec.likelihood == "thesis":  # the normalised rewards at eta = 1
        scaled = rewards / jnp.maximum(jnp.sum(jnp.abs(rewards)), 1e-300)
        eta = 1.0
    q = q_from_arrays(scaled, discounts, radii, distance, present, module_of)
    ll = jnp.sum(softmax_log_likelihood(q, actions, eta, weights))
    return ll, ll - l1_penalty(rewards, l1)


# Module-level jit with the (frozen, hashable) model and convention as a static argument: every
# objective of the same model and padded shape shares one compilation.
@partial(jax.jit, static_argnums=0)
def _single(spec, theta, *args):
    return _total(spec, theta, *args)


@partial(jax.jit, static_argnums=0)
def _batch(spec, thetas, *args):
    return jax.vmap(lambda th: _total(spec, th, *args))(thetas)


@partial(jax.jit, static_argnums=0)
def _value_and_grad(spec, theta, *args):
    return jax.value_and_grad(lambda th: _total(spec, th, *args)[1])(theta)


@partial(jax.jit, static_argnums=(0, 1))
def _hessian(spec, penalized, theta, *args):
    return jax.hessian(lambda th: _total(spec, th, *args)[int(penalized)])(theta)


def padded_size(n: int, minimum: int = 64) -> int:
    """The padded number of decisions for ``n``: the smallest ``m * 2**k >= n`` with ``m`` in
    4..8 (at most 25% padding, few distinct shapes, so few recompilations), at least
    ``minimum``."""
    n = max(int(n), minimum)
    k = max(n.bit_length() - 3, 0)
    m = -(-n // (1 << k))
    return m << k


class Objective:
    """Log likelihood (eq. 2.5) and penalised objective (eq. 2.7) of one model on one data set.

    The decisions are padded (with weight 0) to :func:`padded_size` so that data sets of
    similar size reuse one compilation (JAX recompiles for every new shape).

    Args:
        model: the modular model.
        demos: expert decisions; their features are prepared (aligned, "nearest" reduced) once.
        l1: the L1 weight lambda of eq. 2.7 (0 for plain maximum likelihood).
        weights: ``[N]`` non-negative weight of each decision (default 1; 0 leaves a decision
            out, e.g. the held-out trials of a cross-validation fold).
        pad_to: padded number of decisions (default :func:`padded_size`; ``len(demos)`` for none).
        likelihood: ``"honest"`` (default) or ``"thesis"`` (:data:`LIKELIHOODS`).

    Attributes:
        n_decisions: decisions with a positive weight.
        n_evaluations: parameter vectors evaluated so far (a population of P counts P).
    """

    def __init__(
        self,
        model: ModularModel,
        demos: Demonstrations,
        l1: float = 0.0,
        weights: np.ndarray | None = None,
        pad_to: int | None = None,
        likelihood: str = "honest",
    ) -> None:
        if likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {likelihood!r}")
        if l1 < 0:
            raise ValueError(f"the L1 weight must be >= 0, got {l1}")
        n = len(demos)
        w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (n,):
            raise ValueError(f"weights must have shape ({n},), got {w.shape}")
        if (w < 0).any() or not np.isfinite(w).all():
            raise ValueError("weights must be finite and >= 0")
        if not w.sum() > 0:
            raise ValueError("no decisions to fit: the demonstrations are empty or all weights 0")
        features = model.prepare(demos.features)
        size = padded_size(n) if pad_to is None else int(pad_to)
        if size < n:
            raise ValueError(f"pad_to={size} is smaller than the {n} decisions")
        pad = size - n
        self.model = model
        self.likelihood = likelihood
        self._spec = _Spec(model, likelihood)
        self.l1 = float(l1)
        self.weights = w
        self.n_decisions = int((w > 0).sum())
        self.n_evaluations = 0
        self._args = (
            jnp.asarray(np.pad(features.distance, ((0, pad), (0, 0), (0, 0)))),
            jnp.asarray(np.pad(features.present, ((0, pad), (0, 0)))),
            jnp.asarray(features.module_of),
            jnp.asarray(np.pad(demos.actions, (0, pad))),
            jnp.asarray(np.pad(w, (0, pad))),
            self.l1,
        )

    def log_likelihood(self, theta) -> float:
        """Weighted sum of per-decision log likelihoods (eq. 2.5) at ``theta``."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(_single(self._spec, jnp.asarray(theta), *self._args)[0])

    def penalized(self, theta) -> float:
        """Eq. 2.7: log likelihood minus the L1 term."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(_single(self._spec, jnp.asarray(theta), *self._args)[1])

    def batch(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """Log likelihood and penalised objective of a population ``[P, D]`` in one call."""
        thetas = self.model.check_theta(np.atleast_2d(thetas))
        self.n_evaluations += thetas.shape[0]
        ll, pen = _batch(self._spec, jnp.asarray(thetas), *self._args)
        return np.asarray(ll), np.asarray(pen)

    def value_and_grad(self, theta) -> tuple[float, np.ndarray]:
        """Penalised objective and its exact gradient (autodiff)."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        value, grad = _value_and_grad(self._spec, jnp.asarray(theta), *self._args)
        return float(value), np.asarray(grad)

    def hessian(self, theta, penalized: bool = False) -> np.ndarray:
        """Hessian ``[D, D]`` of the log likelihood (or of the penalised objective)."""
        theta = self.model.check_theta(theta)
        return np.asarray(_hessian(self._spec, bool(penalized), jnp.asarray(theta), *self._args))


def log_likelihood(model: ModularModel, theta, demos: Demonstrations) -> float:
    """Convenience: the log likelihood (eq. 2.5) of ``theta`` on ``demos``."""
    return Objective(model, demos).log_likelihood(theta)
