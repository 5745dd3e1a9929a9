"""The objective: softmax log likelihood of expert actions (thesis eq. 2.5, 2.6) and L1 (eq. 2.7).

``log L(theta) = sum_t [eta * Q(s_t, a_t) - logsumexp_b eta * Q(s_t, b)]``, with log-sum-exp,
the same eta in numerator and normaliser. The penalised objective of eq. 2.7 subtracts
``lambda * sum_m |r_m|``.

:class:`Objective` binds a model to a data set once and exposes jit-compiled, pure functions of
``theta``: single, batched over a population ``[P, D]``, gradient and Hessian. The data are
re-laid out once for speed (:mod:`pmirl.layout`): chosen action first, absent objects as a
constant, decisions innermost, in chunks; the compiled function is specialised to what the model
uses (radius term only for modules with a radius, the zero-discount branch only where a discount
may be 0, no gather). Data arrays are jit arguments, never constants, so one compilation serves
every data set of the same (padded) shape and model. :func:`reference_log_likelihood` is the
plain, general form of the same equations (for tests and benchmarks).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.arbitration import padded_rule_data
from pmirl.features import Demonstrations
from pmirl.layout import (
    CHUNK,
    DTYPES,
    Segment,
    choose,
    encode,
    module_columns,
    segments,
    shared,
    unshareable,
)
from pmirl.model import ModularModel, q_with_rule
from pmirl.softmax import logsumexp_jax


def softmax_log_likelihood(q, actions, eta, weights=None):
    """Per-decision log likelihood ``eta*Q[a_t] - logsumexp(eta*Q)`` (thesis eq. 2.5)."""
    z = eta * q
    chosen = jnp.take_along_axis(z, actions[:, None], axis=1)[:, 0]
    ll = chosen - logsumexp_jax(z, axis=1)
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
    """The static (hashable) part of an objective: model, convention and specialisation."""

    model: ModularModel
    likelihood: str
    segments: tuple[Segment, ...]
    columns: tuple | None = None  # "shared": each module's columns, None where reduced


def _parameters(spec: _Spec, theta):
    """``eta * r`` (as the likelihood convention scales it), discounts, radii, raw rewards."""
    rewards, discounts, radii, eta = spec.model.unpack(theta)
    scaled = rewards
    if spec.likelihood == "thesis":  # the normalised rewards at eta = 1
        scaled, eta = normalized_rewards(rewards), 1.0
    return eta * scaled, discounts, radii, rewards


@jax.custom_jvp
def normalized_rewards(rewards):
    """``n = r / s`` with ``s = sum |r|`` (0 where all rewards are 0), finite gradients everywhere.

    Its derivative is written ``dn = (dr - n * sum(sign(r) dr)) / s``: the quotient rule's
    ``r / s**2`` under- or overflows for tiny ``s`` (0/0 at all-zero rewards, inf at 1e-200).
    """
    total = jnp.sum(jnp.abs(rewards))
    ok = total > 0
    return jnp.where(ok, rewards / jnp.where(ok, total, 1.0), 0.0)


@normalized_rewards.defjvp
def _normalized_rewards_jvp(primals, tangents):
    (rewards,), (dr,) = primals, tangents
    total = jnp.sum(jnp.abs(rewards))
    ok = total > 0
    safe = jnp.where(ok, total, 1.0)
    n = jnp.where(ok, rewards / safe, 0.0)
    dn = (dr - n * jnp.sum(jnp.sign(rewards) * dr)) / safe
    return n, jnp.where(ok, dn, 0.0)


def _chunk_log_likelihood(spec: _Spec, eta_rewards, discounts, radii, distance, weights):
    """Weighted eq. 2.5 on one chunk: ``distance [K, A, B]`` (chosen action first), ``[B]``.

    Everything of one decision (the decays ``gamma ** max(0, d - radius)``, Q and the
    log-sum-exp over its actions) is computed in the features' dtype; the sum over decisions
    is float64. So float32 features compute in float32 per decision (twice the SIMD width and
    no conversions per term: converting every term to float64 made float32 slower than
    float64, docs/speed.md) and accumulate in float64. In float32 each module's decay sums
    are taken relative to the chosen action's (eq. 2.5 only depends on Q differences), so the
    rounding is relative to the Q differences, not to Q (with eta up to 1000, Q's own
    rounding moved a weakly determined discount by 4e-4).
    """
    dtype = distance.dtype
    relative = dtype != jnp.float64
    z = jnp.zeros(distance.shape[1:], dtype)
    for m, seg in enumerate(spec.segments):
        if seg.stop == seg.start:
            continue
        d = distance[seg.start : seg.stop]
        if seg.radius:
            d = jnp.maximum(d - radii[m].astype(dtype), 0.0)
        g = discounts[m]
        decay = jnp.exp(d * jnp.log(jnp.where(g > 0, g, 1.0)).astype(dtype))
        if seg.zero_discount:  # 0 ** 0 = 1 at the object, 0 elsewhere (model.module_q)
            decay = jnp.where(g > 0, decay, (d <= 0).astype(dtype))
        total = jnp.sum(decay, axis=0)
        if relative:
            total = total - total[:1]
        z = z + eta_rewards[m].astype(dtype) * total
    ll = z[0] - logsumexp_jax(z, axis=0)  # z[0] == 0 in float32
    return jnp.dot(ll.astype(jnp.float64), weights)


def _shared_chunk(
    spec: _Spec, eta_rewards, discounts, radii, distance, present, actions, nearest, weights
):
    """Weighted eq. 2.5 on ``b`` decisions of the features themselves (layout ``"shared"``).

    ``distance [b, A, K]``, ``present [b, K]``, ``actions [b]``, ``nearest``: the reduced
    ``[b, A]`` of each module whose :attr:`_Spec.columns` entry is None (absent at 0: a constant
    over the actions, which cancels as in :mod:`pmirl.layout`), ``weights [b]``. Each other
    object is a static column; an absent object's distance (any value, NaN included) is
    replaced by 0 before it is used, so that neither its value nor its gradient can be NaN, and
    its term is masked out.
    """
    z = jnp.zeros(distance.shape[:2])
    reduced = iter(nearest)
    for m, (seg, cols) in enumerate(zip(spec.segments, spec.columns, strict=True)):
        if cols is None:
            terms = [(next(reduced), None)]
        else:
            terms = [(distance[:, :, k], present[:, k : k + 1]) for k in cols]
        g = discounts[m]
        log_g = jnp.log(jnp.where(g > 0, g, 1.0))
        for d, p in terms:
            if p is not None:
                d = jnp.where(p, d, 0.0)
            if seg.radius:
                d = jnp.maximum(d - radii[m], 0.0)
            decay = jnp.exp(d * log_g)
            if seg.zero_discount:  # 0 ** 0 = 1 at the object, 0 elsewhere (model.module_q)
                decay = jnp.where(g > 0, decay, (d <= 0).astype(decay.dtype))
            z = z + (eta_rewards[m] if p is None else jnp.where(p, eta_rewards[m], 0.0)) * decay
    chosen = jnp.take_along_axis(z, actions[:, None], axis=1)[:, 0]
    return jnp.dot(chosen - logsumexp_jax(z, axis=1), weights)


def _shared_log_likelihood(spec: _Spec, params, data, weights, checkpoint: bool):
    """Eq. 2.5 over the features read in place: chunks of :data:`CHUNK` decisions one after
    another (``lax.scan`` of dynamic slices: no copy of the features), then the remainder."""
    chunk = partial(_shared_chunk, spec, *params)
    arrays = (*data, weights)
    n = weights.shape[0]
    full = n // CHUNK

    def rows(start, size):
        return jax.tree_util.tree_map(
            lambda x: jax.lax.dynamic_slice_in_dim(x, start, size), arrays
        )

    def at(c):  # the slices are taken inside the checkpoint: its residual is c, not a slice
        return chunk(*rows(c * CHUNK, CHUNK))

    step = jax.checkpoint(at) if checkpoint else at
    ll = jnp.zeros((), jnp.float64)
    if full:
        ll, _ = jax.lax.scan(lambda total, c: (total + step(c), None), ll, jnp.arange(full))
    if n > full * CHUNK:
        ll = ll + chunk(*rows(full * CHUNK, n - full * CHUNK))
    return ll


def pure_objective(
    spec: _Spec, theta, distance, weights, l1, scan: bool = False, parallel: bool = False
):
    """Log likelihood and penalised objective (eq. 2.5, 2.7) over all chunks ``[C, K, A, B]``
    (or the features themselves, layout ``"shared"``: ``distance`` is then
    ``(distance [N, A, K], present, actions, nearest)``, ``weights [N]``).

    The pure, traceable function behind :class:`Objective` (``spec`` and ``data`` are its
    :attr:`Objective.spec` and :attr:`Objective.data`), for code that compiles its own loops
    around it (:mod:`pmirl.fitting.batched`).

    The chunks run one after another (``lax.scan``), so temporaries are the size of one chunk;
    ``scan=True`` (for gradients) recomputes each chunk's forward pass in the backward pass
    (``jax.checkpoint``), so the memory of a gradient is that of one chunk too.
    ``parallel=True`` (for single values) computes all chunks at once (``vmap``): XLA then
    reads the distances in one fused pass (1.7x faster than the scan on 1e5 to 1e6 decisions,
    whose loop copied each chunk first), with temporaries of about one ``[A, N]`` float64.
    """
    eta_rewards, discounts, radii, rewards = _parameters(spec, theta)
    if spec.columns is not None:  # layout "shared": the features themselves
        params = (eta_rewards, discounts, radii)
        ll = _shared_log_likelihood(spec, params, distance, weights, checkpoint=scan)
        return ll, ll - l1_penalty(rewards, l1)
    if spec.model.rule.name != "sum":  # pmirl.arbitration: distance is the general layout
        d, present, of, actions = distance
        extra = spec.model.rule_parameters(theta)
        q = q_with_rule(spec.model.rule, extra, eta_rewards, discounts, radii, d, present, of)
        ll = jnp.sum(softmax_log_likelihood(q, actions, 1.0, weights))
        return ll, ll - l1_penalty(rewards, l1)
    chunk = partial(_chunk_log_likelihood, spec, eta_rewards, discounts, radii)
    if distance.shape[0] == 1:
        ll = chunk(distance[0], weights[0])
    elif parallel and not scan:
        ll = jnp.sum(jax.vmap(chunk)(distance, weights))
    else:
        step = jax.checkpoint(chunk) if scan else chunk
        ll, _ = jax.lax.scan(
            lambda acc, xs: (acc + step(*xs), None), jnp.zeros((), jnp.float64), (distance, weights)
        )
    return ll, ll - l1_penalty(rewards, l1)


# Module-level jit with the (frozen, hashable) spec as a static argument: every objective of the
# same model and padded shape shares one compilation. Each returns one array (one transfer to
# the host per call) and takes ``theta`` as a NumPy array (no separate device_put): an optimizer
# calls these thousands of times, and the per-call overhead was as large as the computation on
# a few thousand decisions (docs/speed.md).
@partial(jax.jit, static_argnums=0)
def _single(spec, theta, *args):
    return jnp.stack(pure_objective(spec, theta, *args, parallel=True))


@partial(jax.jit, static_argnums=0)
def _batch(spec, thetas, *args):
    return jnp.stack(jax.vmap(lambda th: pure_objective(spec, th, *args))(thetas))


def _penalized(spec, *args):
    """``theta -> (penalised objective, log likelihood)``, for ``value_and_grad(has_aux=True)``."""

    def value(theta):
        ll, pen = pure_objective(spec, theta, *args, scan=True)
        return pen, ll

    return value


def _flat_value_and_grad(spec, theta, *args):
    """``[penalised objective, log likelihood, gradient of the penalised objective...]``."""
    (value, ll), grad = jax.value_and_grad(_penalized(spec, *args), has_aux=True)(theta)
    return jnp.concatenate([value[None], ll[None], grad])


@partial(jax.jit, static_argnums=0)
def _value_and_grad(spec, theta, *args):
    return _flat_value_and_grad(spec, theta, *args)


@partial(jax.jit, static_argnums=0)
def _batch_value_and_grad(spec, thetas, *args):
    return jax.vmap(lambda th: _flat_value_and_grad(spec, th, *args))(thetas)


@partial(jax.jit, static_argnums=(0, 1))
def _hessian(spec, penalized, theta, *args):
    return jax.hessian(lambda th: pure_objective(spec, th, *args, scan=True)[int(penalized)])(theta)


def padded_size(n: int, minimum: int = 64) -> int:
    """The padded number of decisions for ``n``: the smallest ``m * 2**k >= n`` with ``m`` in
    4..8 (at most 25% padding, few distinct shapes, so few recompilations), at least
    ``minimum``."""
    n = max(int(n), minimum)
    k = max(n.bit_length() - 3, 0)
    m = -(-n // (1 << k))
    return m << k


def _check_weights(weights, n: int) -> np.ndarray:
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},), got {w.shape}")
    if (w < 0).any() or not np.isfinite(w).all():
        raise ValueError("weights must be finite and >= 0")
    if not w.sum() > 0:
        raise ValueError("no decisions to fit: the demonstrations are empty or all weights 0")
    return w


class Objective:
    """Log likelihood (eq. 2.5) and penalised objective (eq. 2.7) of one model on one data set.

    The decisions are padded (with weight 0) to :func:`padded_size` so that data sets of
    similar size reuse one compilation (JAX recompiles for every new shape).

    Args:
        model: the modular model.
        demos: expert decisions; their features are laid out once (:func:`pmirl.layout.encode`).
        l1: the L1 weight lambda of eq. 2.7 (0 for plain maximum likelihood).
        weights: ``[N]`` non-negative weight of each decision (default 1; 0 leaves a decision
            out, e.g. the held-out trials of a cross-validation fold).
        pad_to: padded number of decisions (default :func:`padded_size`; ``len(demos)`` for none).
        likelihood: ``"honest"`` (default) or ``"thesis"`` (:data:`LIKELIHOODS`).
        dtype: ``"float64"`` (default) or ``"float32"``: the distances are stored and each
            decision's decays, Q and log-sum-exp computed in this type (float32 halves memory
            and is faster); the sum over decisions is float64 either way.
        layout: ``"copy"`` re-lays the distances out once (:func:`pmirl.layout.encode`: fast
            values, a second copy of the features in float64); ``"shared"`` reads the features
            in place (:func:`pmirl.layout.shared`: the memory of the features once, gradients
            as fast, values slower; float64, the "sum" rule and no padding only);
            ``"auto"`` (default) shares them only where the copy (of at least 64 MiB) would
            take more than a quarter of the available memory (:func:`pmirl.layout.choose`).

    Attributes:
        layout: the layout used, ``"copy"`` or ``"shared"``.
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
        dtype: str = "float64",
        layout: str = "auto",
    ) -> None:
        if likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {likelihood!r}")
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, got {dtype!r}")
        if l1 < 0:
            raise ValueError(f"the L1 weight must be >= 0, got {l1}")
        n = len(demos)
        w = _check_weights(weights, n)
        size = padded_size(n) if pad_to is None else int(pad_to)
        if size < n:
            raise ValueError(f"pad_to={size} is smaller than the {n} decisions")
        self.model = model
        self.likelihood = likelihood
        self.dtype = dtype
        segs = segments(model, demos.features)
        copy_bytes = size * demos.features.n_actions * segs[-1].stop * np.dtype(dtype).itemsize
        reason = unshareable(model, n, n if pad_to is None else size, dtype)  # shared: no padding
        self.layout = choose(layout, reason, copy_bytes)
        columns = module_columns(model, demos.features) if self.layout == "shared" else None
        self._spec = _Spec(model, likelihood, segs, columns)
        self.l1 = float(l1)
        self.weights = w
        self.n_decisions = int((w > 0).sum())
        self.n_evaluations = 0
        if self.layout == "shared":
            distance, weights_ = shared(model, demos, w)
        elif model.rule.name == "sum":
            distance, weights_ = encode(model, demos, w, size, dtype)
        else:  # a combination rule (pmirl.arbitration): the general [N, A, K] layout, padded
            distance, weights_ = padded_rule_data(model.prepare(demos.features), demos, w, size)
        self._args = (distance, weights_, self.l1)

    @property
    def data(self) -> tuple:
        """The jit arguments after ``theta``: distances ``[C, K, A, B]``, weights ``[C, B]``, l1
        (layout ``"shared"``: ``(distance, present, actions, nearest)``, weights ``[N]``, l1).

        With :attr:`spec`, what :mod:`pmirl.fitting.batched` stacks to fit many data sets at once.
        """
        return self._args

    @property
    def spec(self) -> _Spec:
        """The static part (model, convention, specialisation) of the compiled function."""
        return self._spec

    def log_likelihood(self, theta) -> float:
        """Weighted sum of per-decision log likelihoods (eq. 2.5) at ``theta``."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(np.asarray(_single(self._spec, theta, *self._args))[0])

    def penalized(self, theta) -> float:
        """Eq. 2.7: log likelihood minus the L1 term."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        return float(np.asarray(_single(self._spec, theta, *self._args))[1])

    def batch(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """Log likelihood and penalised objective of a population ``[P, D]`` in one call."""
        thetas = self.model.check_theta(np.atleast_2d(thetas))
        self.n_evaluations += thetas.shape[0]
        ll, pen = np.asarray(_batch(self._spec, thetas, *self._args))
        return ll, pen

    def value_and_grad(self, theta) -> tuple[float, np.ndarray]:
        """Penalised objective and its exact gradient (autodiff)."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        out = np.asarray(_value_and_grad(self._spec, theta, *self._args))
        return float(out[0]), out[2:]

    def values_at(self, theta) -> tuple[float, float]:
        """Log likelihood and penalised objective at ``theta`` by the compiled function of
        :meth:`value_and_grad` (an optimizer's end point: no compilation of its own)."""
        theta = self.model.check_theta(theta)
        self.n_evaluations += 1
        out = np.asarray(_value_and_grad(self._spec, theta, *self._args))
        return float(out[1]), float(out[0])

    def batch_value_and_grad(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """Penalised objectives ``[P]`` and gradients ``[P, D]`` of a population in one call."""
        thetas = self.model.check_theta(np.atleast_2d(thetas))
        self.n_evaluations += thetas.shape[0]
        out = np.asarray(_batch_value_and_grad(self._spec, thetas, *self._args))
        return out[:, 0], out[:, 2:]

    def hessian(self, theta, penalized: bool = False) -> np.ndarray:
        """Hessian ``[D, D]`` of the log likelihood (or of the penalised objective)."""
        theta = self.model.check_theta(theta)
        return np.asarray(_hessian(self._spec, bool(penalized), theta, *self._args))


# ----- the general form (reference) ---------------------------------------------------------


@partial(jax.jit, static_argnums=(0, 1))
def _reference(model, likelihood, theta, distance, present, module_of, actions, weights):
    rewards, discounts, radii, eta = model.unpack(theta)
    if likelihood == "thesis":
        rewards, eta = normalized_rewards(rewards), 1.0
    extra = model.rule_parameters(theta)
    q = q_with_rule(model.rule, extra, rewards, discounts, radii, distance, present, module_of)
    return jnp.sum(softmax_log_likelihood(q, actions, eta, weights))


def reference_log_likelihood(
    model: ModularModel,
    theta,
    demos: Demonstrations,
    weights: np.ndarray | None = None,
    likelihood: str = "honest",
) -> float:
    """Eq. 2.5 in its general form: masks, gather, ``[N, A, K]`` layout, float64, no chunks.

    The specialised :class:`Objective` must agree with it (tested); it is also the benchmark's
    same-math reference inside pmirl.
    """
    f = model.prepare(demos.features)
    w = _check_weights(weights, len(demos))
    value = _reference(
        model,
        likelihood,
        jnp.asarray(model.check_theta(theta)),
        *(jnp.asarray(a) for a in (f.distance, f.present, f.module_of, demos.actions, w)),
    )
    return float(value)


def log_likelihood(model: ModularModel, theta, demos: Demonstrations) -> float:
    """Convenience: the log likelihood (eq. 2.5) of ``theta`` on ``demos``."""
    return Objective(model, demos).log_likelihood(theta)
