"""The objective: softmax log likelihood of expert actions (thesis eq. 2.5, 2.6) and L1 (eq. 2.7).

``log L(theta) = sum_t [eta * Q(s_t, a_t) - logsumexp_b eta * Q(s_t, b)]``, in float64 with
log-sum-exp, the same eta in numerator and normaliser. The penalised objective of eq. 2.7
subtracts ``lambda * sum_m |r_m|``.

:class:`Objective` binds a model to a data set once (geometry already in the features) and
exposes jit-compiled, pure functions of ``theta``: single, batched over a population ``[P, D]``,
gradient and Hessian. Data arrays are passed as jit arguments, never baked in as constants, so
one compilation serves every data set of the same shape.
"""

from __future__ import annotations

from functools import partial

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


def _total(model: ModularModel, theta, distance, present, module_of, actions, l1):
    rewards, discounts, radii, eta = model.unpack(theta)
    q = q_from_arrays(rewards, discounts, radii, distance, present, module_of)
    ll = jnp.sum(softmax_log_likelihood(q, actions, eta))
    return ll, ll - l1_penalty(rewards, l1)


class Objective:
    """Log likelihood and penalised objective of one model on one data set.

    Args:
        model: the modular model.
        demos: expert decisions; their features are prepared (aligned, "nearest" reduced) once.
        l1: the L1 weight lambda of eq. 2.7 (0 for plain maximum likelihood).

    Attributes:
        n_evaluations: how many parameter vectors have been evaluated (a population counts P).
    """

    def __init__(self, model: ModularModel, demos: Demonstrations, l1: float = 0.0) -> None:
        if l1 < 0:
            raise ValueError(f"the L1 weight must be >= 0, got {l1}")
        if len(demos) == 0:
            raise ValueError("no decisions to fit: the demonstrations are empty")
        self.model = model
        self.l1 = float(l1)
        features = model.prepare(demos.features)
        self.n_decisions = len(demos)
        self._args = (
            jnp.asarray(features.distance),
            jnp.asarray(features.present),
            jnp.asarray(features.module_of),
            jnp.asarray(demos.actions),
            self.l1,
        )
        self.n_evaluations = 0
        total = partial(_total, model)
        self._single = jax.jit(total)
        self._batch = jax.jit(jax.vmap(total, in_axes=(0, None, None, None, None, None)))
        self._penalized_grad = jax.jit(jax.value_and_grad(lambda th, *a: total(th, *a)[1]))
        self._penalized_hess = jax.jit(jax.hessian(lambda th, *a: total(th, *a)[1]))
        self._ll_hess = jax.jit(jax.hessian(lambda th, *a: total(th, *a)[0]))

    def log_likelihood(self, theta) -> float:
        """Sum of per-decision log likelihoods (eq. 2.5) at ``theta``."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(self._single(jnp.asarray(theta), *self._args)[0])

    def penalized(self, theta) -> float:
        """Eq. 2.7: log likelihood minus the L1 term."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(self._single(jnp.asarray(theta), *self._args)[1])

    def batch(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """Log likelihood and penalised objective of a population ``[P, D]`` in one call."""
        thetas = self.model.check_theta(np.atleast_2d(thetas))
        self.n_evaluations += thetas.shape[0]
        ll, pen = self._batch(jnp.asarray(thetas), *self._args)
        return np.asarray(ll), np.asarray(pen)

    def value_and_grad(self, theta) -> tuple[float, np.ndarray]:
        """Penalised objective and its exact gradient (autodiff)."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        value, grad = self._penalized_grad(jnp.asarray(theta), *self._args)
        return float(value), np.asarray(grad)

    def hessian(self, theta, penalized: bool = False) -> np.ndarray:
        """Hessian ``[D, D]`` of the log likelihood (or of the penalised objective)."""
        theta = self.model.check_theta(theta)
        fn = self._penalized_hess if penalized else self._ll_hess
        return np.asarray(fn(jnp.asarray(theta), *self._args))


def log_likelihood(model: ModularModel, theta, demos: Demonstrations) -> float:
    """Convenience: the log likelihood (eq. 2.5) of ``theta`` on ``demos``."""
    return Objective(model, demos).log_likelihood(theta)
