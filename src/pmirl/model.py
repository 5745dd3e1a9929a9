"""The parameterized modular model: parameter vector <-> module parameters, Q values, policy.

Thesis eq. 2.1 and 2.2: the global Q is the sum of module Qs,
``Q(s, a) = sum_k present_k * r_m(k) * gamma_m(k) ** max(0, d_k(s, a) - radius_m(k))``.
Eq. 2.3: the softmax policy ``pi(a | s) ∝ exp(eta * Q(s, a))``.

The parameter vector ``theta`` lists, module by module, the free parameters of each module
(reward, discount, radius; those not fixed), in :attr:`ModularModel.parameter_names` order.

Reward scale and eta are confounded: with ``estimate_eta=True`` the rewards in
``theta`` are *scaled* rewards ``u = eta * r`` (eta itself held at 1), bounded by the module's
reward bounds times ``eta_max``; the fitted confidence is then ``eta = sum |u|`` and the
normalised rewards ``u / sum |u|``. With ``estimate_eta=False`` eta is fixed (the thesis: 1) and
the rewards stay within their bounds. :meth:`ModularModel.normalize` reports both the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pmirl._jax import jnp
from pmirl.arbitration import SUM, Rule, combined_q
from pmirl.features import Features
from pmirl.mdp import softmax_policy
from pmirl.modules import Module


def module_q(reward, discount, radius, distance, xp=jnp):
    """Q of one module instance (thesis eq. 2.2, Figure 2.1): ``r * gamma ** max(0, d - radius)``.

    Written as ``exp(excess * log(gamma))``; a discount of exactly 0 gives ``0 ** 0 = 1`` at the
    object and 0 elsewhere (a floor such as ``log(max(gamma, 1e-300))`` would give
    ``1e-300 ** 1e-5 = 0.993`` just off the object), with finite gradients. ``xp`` is the array
    module: ``jax.numpy`` (traceable, for the objective) or ``numpy`` (no dispatch or
    compilation, for one-off Q values).
    """
    excess = xp.maximum(distance - radius, 0.0)
    positive = discount > 0
    log_discount = xp.log(xp.where(positive, discount, 1.0))
    decay = xp.where(positive, xp.exp(excess * log_discount), xp.where(excess > 0, 0.0, 1.0))
    return reward * decay


def q_from_arrays(rewards, discounts, radii, distance, present, module_of, xp=jnp):
    """Global Q ``[N, A]`` (thesis eq. 2.1) from per-module parameter arrays ``[M]``."""
    per_object = module_q(
        rewards[module_of], discounts[module_of], radii[module_of], distance, xp
    )  # [N, A, K]
    return xp.sum(xp.where(present[:, None, :], per_object, 0.0), axis=-1)


def q_with_rule(rule, rule_params, rewards, discounts, radii, distance, present, module_of, xp=jnp):
    """Global Q ``[N, A]`` with the modules combined by ``rule`` (:mod:`pmirl.arbitration`).

    ``rule.name == "sum"`` is :func:`q_from_arrays` (eq. 2.1); the other rules weight the module
    Q values by state-dependent gates of the module's nearest-object distance.
    """
    if rule.name == "sum":
        return q_from_arrays(rewards, discounts, radii, distance, present, module_of, xp)
    per_object = module_q(rewards[module_of], discounts[module_of], radii[module_of], distance, xp)
    m = rewards.shape[0]
    return combined_q(rule.name, rule_params, per_object, present, module_of, distance, m, xp)


@dataclass(frozen=True)
class ModularModel:
    """Modules plus the treatment of eta.

    Args:
        modules: the modules, in the order of the parameter vector.
        estimate_eta: fit eta jointly (through scaled rewards, module docstring) or fix it.
        eta: the fixed confidence when ``estimate_eta`` is False.
        eta_max: with ``estimate_eta``, the largest eta the rewards' bounds allow.
        rule: how the module Q values combine (:class:`pmirl.arbitration.Rule`, or its name);
            default the sum of eq. 2.1. Its parameters follow the modules' in ``theta``.
    """

    modules: tuple[Module, ...]
    estimate_eta: bool = False
    eta: float = 1.0
    eta_max: float = 100.0
    rule: Rule = SUM

    def __post_init__(self) -> None:
        modules = tuple(self.modules)
        if not modules:
            raise ValueError("a ModularModel needs at least one module")
        names = [m.name for m in modules]
        if len(set(names)) != len(names):
            raise ValueError(f"module names must be unique, got {names}")
        if not self.eta > 0:
            raise ValueError(f"eta must be positive, got {self.eta}")
        if not self.eta_max > 0:
            raise ValueError(f"eta_max must be positive, got {self.eta_max}")
        object.__setattr__(self, "modules", modules)
        rule = Rule(self.rule) if isinstance(self.rule, str) else self.rule
        if not isinstance(rule, Rule):
            raise TypeError(f"rule must be a pmirl.arbitration.Rule or its name, got {rule!r}")
        object.__setattr__(self, "rule", rule)

    # ----- parameter layout -------------------------------------------------------------
    @property
    def module_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modules)

    def _layout(self) -> list[tuple[int, str, tuple[float, float]]]:
        out = []
        scale = self.eta_max if self.estimate_eta else 1.0
        for i, module in enumerate(self.modules):
            for kind, (lo, hi) in module.free_parameters():
                if kind == "reward":
                    lo, hi = lo * scale, hi * scale
                out.append((i, kind, (lo, hi)))
        return out

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the entries of ``theta``, e.g. ``("target.reward", "target.discount")``."""
        names = tuple(f"{self.modules[i].name}.{kind}" for i, kind, _ in self._layout())
        return names + tuple(name for name, _ in self._rule_layout())

    def _rule_layout(self) -> list[tuple[str, tuple[float, float]]]:
        """Names and bounds of the combination rule's parameters (after the modules')."""
        return self.rule.parameters(self.module_names)

    def rule_parameters(self, theta):
        """The combination rule's entries of ``theta`` (empty for the sum); NumPy or JAX."""
        return theta[..., len(self._layout()) :]

    @property
    def bounds(self) -> np.ndarray:
        """``[D, 2]`` lower and upper bounds of ``theta``."""
        rows = [b for _, _, b in self._layout()] + [b for _, b in self._rule_layout()]
        return np.array(rows, dtype=np.float64).reshape(len(rows), 2)

    @property
    def unit_cube(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, span)``: ``theta = lo + span * u`` maps the unit cube onto the bounds, where
        the optimizers search (span 1 where a parameter's two bounds coincide)."""
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return lo, np.where(hi > lo, hi - lo, 1.0)

    @property
    def n_parameters(self) -> int:
        return len(self._layout()) + len(self._rule_layout())

    def _base_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rewards = np.array(
            [m.fixed_reward if m.fixed_reward is not None else 0.0 for m in self.modules],
            dtype=np.float64,
        )
        discounts = np.array(
            [m.fixed_discount if m.fixed_discount is not None else 1.0 for m in self.modules]
        )
        radii = np.array([m.radius for m in self.modules], dtype=np.float64)
        return rewards, discounts, radii

    def unpack(self, theta):
        """Per-module arrays ``rewards, discounts, radii`` ([M] each) and ``eta`` from ``theta``.

        Works on NumPy and JAX arrays alike (it is used inside jit-compiled objectives). A
        NumPy ``theta`` gives NumPy arrays (eager JAX would dispatch one small computation per
        parameter, about a millisecond each: seconds in a study's scoring of its fits).
        """
        numpy = isinstance(theta, np.ndarray)
        rewards, discounts, radii = (a if numpy else jnp.asarray(a) for a in self._base_arrays())
        arrays = {"reward": rewards, "discount": discounts, "radius": radii}
        for j, (i, kind, _) in enumerate(self._layout()):
            if numpy:
                arrays[kind][i] = theta[j]
            else:
                arrays[kind] = arrays[kind].at[i].set(theta[j])
        eta = 1.0 if self.estimate_eta else self.eta
        return arrays["reward"], arrays["discount"], arrays["radius"], eta

    def pack(
        self,
        rewards,
        discounts,
        radii=None,
        eta: float | None = None,
        rule_params=None,
    ) -> np.ndarray:
        """The ``theta`` for given module parameters (fixed ones are checked, not packed).

        With ``estimate_eta`` the rewards are scaled by ``eta`` (default 1) into ``theta``.
        ``rule_params``: the combination rule's parameters (default
        :meth:`pmirl.arbitration.Rule.defaults`).
        """
        m = len(self.modules)
        rewards = np.broadcast_to(np.asarray(rewards, dtype=np.float64), (m,))
        discounts = np.broadcast_to(np.asarray(discounts, dtype=np.float64), (m,))
        radii = np.broadcast_to(
            np.asarray([mod.radius for mod in self.modules] if radii is None else radii, float),
            (m,),
        )
        if ((discounts < 0) | (discounts > 1)).any():
            raise ValueError(f"discounts must lie in [0, 1], got {discounts.tolist()}")
        if (radii < 0).any():
            raise ValueError(f"radii must be >= 0, got {radii.tolist()}")
        if self.estimate_eta:
            rewards = rewards * (1.0 if eta is None else float(eta))
        elif eta is not None and not np.isclose(eta, self.eta):
            raise ValueError(f"this model fixes eta at {self.eta}; got eta={eta}")
        values = {"reward": rewards, "discount": discounts, "radius": radii}
        theta = np.array([values[kind][i] for i, kind, _ in self._layout()], dtype=np.float64)
        extra = self.rule.defaults(self.module_names) if rule_params is None else rule_params
        extra = np.asarray(extra, dtype=np.float64).reshape(-1)
        if extra.size != len(self._rule_layout()):
            raise ValueError(
                f"rule {self.rule.name!r} takes {len(self._rule_layout())} parameters "
                f"{[n for n, _ in self._rule_layout()]}, got {extra.size}"
            )
        return np.concatenate([theta, extra])

    def check_theta(self, theta) -> np.ndarray:
        """``theta`` as a float64 array, with a clear error for a wrong length or NaN."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape[-1:] != (self.n_parameters,):
            raise ValueError(
                f"theta must have {self.n_parameters} entries {self.parameter_names}, "
                f"got shape {theta.shape}"
            )
        if np.isnan(theta).any():
            raise ValueError("theta contains NaN")
        return theta

    def named(self, theta) -> dict[str, float]:
        """``theta`` as a dict by parameter name."""
        theta = self.check_theta(theta)
        return dict(zip(self.parameter_names, map(float, theta), strict=True))

    def normalize(self, theta) -> dict[str, np.ndarray | float]:
        """Normalised rewards (absolute values sum to 1) and the eta that goes with them.

        ``normalized_rewards * eta`` gives the same policy as ``theta``: the reported eta is the
        confidence on the normalised scale, comparable across fits and models.
        """
        rewards, discounts, radii, eta = (
            np.asarray(a) for a in self.unpack(self.check_theta(theta))
        )
        scale = float(np.abs(rewards).sum())
        normalized = rewards / scale if scale > 0 else np.full_like(rewards, np.nan)
        return {
            "rewards": rewards,
            "normalized_rewards": normalized,
            "discounts": discounts,
            "radii": radii,
            "eta": float(eta) * scale,
        }

    # ----- features and Q ---------------------------------------------------------------
    def prepare(self, features: Features) -> Features:
        """Align features with the modules and reduce "nearest" modules to one instance.

        Raises:
            ValueError: a module has no matching name in the features.
        """
        index = {name: i for i, name in enumerate(features.module_names)}
        missing = [m.name for m in self.modules if m.name not in index]
        if missing:
            raise ValueError(
                f"unknown module name(s) {missing}: the features have {features.module_names}"
            )
        distances, presents, module_of = [], [], []
        nearest = None
        for i, module in enumerate(self.modules):
            src = index[module.name]
            if module.objects == "nearest":
                if nearest is None:
                    nearest = features.nearest()
                distances.append(nearest.distance[:, :, src : src + 1])
                presents.append(nearest.present[:, src : src + 1])
                module_of.append(np.array([i]))
            else:
                cols = np.flatnonzero(features.module_of == src)
                distances.append(features.distance[:, :, cols])
                presents.append(features.present[:, cols])
                module_of.append(np.full(cols.size, i))
        return Features(
            np.concatenate(distances, axis=2),
            np.concatenate(presents, axis=1),
            np.concatenate(module_of),
            self.module_names,
        )

    def q_values(self, theta, features: Features, prepared: bool = False) -> np.ndarray:
        """Global Q ``[N, A]`` (thesis eq. 2.1, 2.2) of ``theta`` on ``features``."""
        theta = self.check_theta(theta)
        f = features if prepared else self.prepare(features)
        rewards, discounts, radii, _ = (np.asarray(a, dtype=np.float64) for a in self.unpack(theta))
        # NumPy, not eager JAX: eager JAX compiles anew for every array shape.
        extra = np.asarray(self.rule_parameters(theta), dtype=np.float64)
        return q_with_rule(
            self.rule, extra, rewards, discounts, radii, f.distance, f.present, f.module_of, np
        )

    def policy(self, theta, features: Features, prepared: bool = False) -> np.ndarray:
        """Softmax action probabilities ``[N, A]`` (thesis eq. 2.3)."""
        q = self.q_values(theta, features, prepared)
        _, _, _, eta = self.unpack(self.check_theta(theta))
        return softmax_policy(q, float(eta))
