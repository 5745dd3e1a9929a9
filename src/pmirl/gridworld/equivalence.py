"""Parameter sets that explain the same greedy policy (thesis Table 4.1, section 4.1).

The thesis explains a wrongly recovered discount by "a range of parameters [that] can explain
the same observed policy"; :func:`policy_equivalent_set` measures that range directly on a grid
of candidates, without eta (a greedy policy only depends on the ordering of the Q values, so on
the rewards up to scale).
"""

from __future__ import annotations

import numpy as np

from pmirl.metrics import best_action_sets
from pmirl.model import ModularModel


def discount_basis(model: ModularModel, features, gammas: np.ndarray) -> np.ndarray:
    """``[M, G, A*N]``: per module and grid discount, ``sum_objects gamma ** excess`` at every
    decision and action (action-major), so that ``Q = sum_m r_m basis[m, g_m]`` (eq. 2.1, 2.2)."""
    prepared = model.prepare(features)
    n, a = prepared.distance.shape[:2]
    radii = np.array([mod.radius for mod in model.modules])[prepared.module_of]
    excess = np.maximum(prepared.distance - radii, 0.0).transpose(1, 0, 2).reshape(a * n, -1)
    present = np.tile(prepared.present, (a, 1))  # [A*N, K]
    basis = np.zeros((len(model.modules), gammas.size, n * a))
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(excess.shape[1]):
            powers = np.where(excess[None, :, k] == 0, 1.0, gammas[:, None] ** excess[None, :, k])
            basis[prepared.module_of[k]] += powers * present[None, :, k]
    return basis


def candidate_rewards(m: int, axis: np.ndarray) -> np.ndarray:
    """``[R, M]`` rewards scaled so that ``max |r| = 1``: one module at +-1, the others on
    ``axis``."""
    others = (
        np.stack(np.meshgrid(*([axis] * (m - 1)), indexing="ij"), -1).reshape(-1, m - 1)
        if m > 1
        else np.zeros((1, 0))
    )
    return np.concatenate(
        [np.insert(others, i, sign, axis=1) for i in range(m) for sign in (1.0, -1.0)]
    )


SCREENS = (16, 4)
"""Decision strides of the screening passes of :func:`_equivalent`: every 16th decision
first (for all candidates), then every 4th (for those that passed), then all."""


def _q(rewards: np.ndarray, basis_g: np.ndarray) -> np.ndarray:
    """``Q = sum_m r_m basis_m``: rewards ``[..., R, M]`` and per-module bases ``[..., M, C]``
    to ``[..., R, C]``, summed module by module (the same rounding whatever the shapes)."""
    q = rewards[..., :, 0, None] * basis_g[..., None, 0, :]
    for k in range(1, rewards.shape[-1]):
        q = q + rewards[..., :, k, None] * basis_g[..., None, k, :]
    return q


def _passes(q: np.ndarray, best: np.ndarray, tolerance: float) -> np.ndarray:
    """``q [..., A, C]`` of candidates: at every decision the best truly-best action
    (``best [A, C]``) beats every other action by more than ``tolerance``."""
    top_best = np.where(best, q, -np.inf).max(axis=-2)
    top_wrong = np.where(best, -np.inf, q).max(axis=-2)
    return (top_wrong < top_best - tolerance).all(axis=-1)


def _survivors(per_action, rewards, gidx, g, r, best_t, decisions, tolerance) -> np.ndarray:
    """Which candidates ``(gidx[g], rewards[r])`` pass :func:`_passes` on ``decisions``."""
    keep = np.zeros(g.size, dtype=bool)
    modules = np.arange(per_action.shape[0])
    for j in range(0, g.size, 2048):
        gj, rj = g[j : j + 2048], r[j : j + 2048]
        basis_g = per_action[modules, gidx[gj]][..., decisions]  # [s, M, A, D]
        shape = basis_g.shape
        q = _q(rewards[rj][:, None, :], basis_g.reshape(shape[0], shape[1], -1))[:, 0]
        keep[j : j + 2048] = _passes(q.reshape(-1, *shape[2:]), best_t[:, decisions], tolerance)
    return keep


def _equivalent(basis, rewards, gidx, best: np.ndarray, atol: float, block: int = 64):
    """``[G, R]``: at every decision the best truly-best action beats every other action by
    more than the tie tolerance (so no other action is among the candidate's best).

    Screened with the same arithmetic (:data:`SCREENS`): a candidate must pass on a subset of
    the decisions (a necessary condition, checked for all candidates at once in blocks of
    discount combinations), then on a larger one, then on every decision; few reach the last.
    """
    m = basis.shape[0]
    n, a = best.shape
    tolerance = atol * max(float(np.abs(basis).max(axis=(1, 2)).sum()), 1.0)
    per_action = basis.reshape(m, basis.shape[1], a, n)
    best_t = np.asarray(best, dtype=bool).T  # [A, N]
    first = np.arange(0, n, SCREENS[0])
    out = np.zeros((len(gidx), len(rewards)), dtype=bool)
    for lo in range(0, len(gidx), block):
        sub = per_action[np.arange(m), gidx[lo : lo + block]][..., first]  # [b, M, A, S]
        q = _q(rewards, sub.reshape(sub.shape[0], m, -1))
        out[lo : lo + block] = _passes(q.reshape(*q.shape[:2], a, -1), best_t[:, first], tolerance)
    for stride in (*SCREENS[1:], 1):
        g, r = np.nonzero(out)
        decisions = np.arange(0, n, stride)
        out[g, r] = _survivors(per_action, rewards, gidx, g, r, best_t, decisions, tolerance)
    return out


def policy_equivalent_set(
    model: ModularModel,
    features,
    q_true: np.ndarray,
    n_grid: int = 21,
    max_candidates: int = 1_000_000,
    atol: float = 1e-9,
) -> dict | None:
    """Every grid parameter set whose greedy policy agrees with ``q_true`` on all decisions.

    The candidates are the rewards scaled so that ``max_m |r_m| = 1``
    (:func:`candidate_rewards` on ``linspace(-1, 1, n_grid)``) times discounts on
    ``linspace(0, 1, n_grid)`` per module; a candidate is *equivalent* when at every decision
    each of its best actions (within a tolerance ``atol`` times the largest possible ``|Q|``)
    is a true best action. So it has policy agreement 1 whatever its tie-break, and a
    candidate indifferent between a good and a bad move (e.g. a discount of 1, which makes a
    module's Q constant) is not equivalent.

    Args:
        model: gives the modules (object mode, radii) of the candidates; eta is irrelevant.
        features: the decisions (all states of a layout).
        q_true: ``[N, A]`` the expert's Q.
        n_grid: grid points per axis.
        max_candidates: return None above this many candidates (many modules).
        atol: tolerance for a candidate's ties, relative to the largest possible ``|Q|``.

    Returns:
        ``{"n_candidates", "n_equivalent", "grid", "ranges": {label: [lo, hi] or None}}`` with
        labels ``r1..rM`` (rewards / max|r|) and ``gamma1..gammaM``, or None (too many).
    """
    m = len(model.modules)
    gammas = np.linspace(0.0, 1.0, n_grid)
    if m * 2 * n_grid ** (m - 1) * n_grid**m > max_candidates:
        return None
    basis = discount_basis(model, features, gammas)
    rewards = candidate_rewards(m, np.linspace(-1.0, 1.0, n_grid))
    gidx = np.stack(np.meshgrid(*([np.arange(n_grid)] * m), indexing="ij"), -1).reshape(-1, m)
    best = np.asarray(best_action_sets(q_true))
    equivalent = _equivalent(basis, rewards, gidx, best, atol).ravel()
    values = np.concatenate(
        [np.tile(rewards, (len(gidx), 1)), gammas[np.repeat(gidx, len(rewards), axis=0)]], axis=1
    )
    labels = [f"r{i + 1}" for i in range(m)] + [f"gamma{i + 1}" for i in range(m)]
    ranges = {
        label: (
            [
                round(float(values[equivalent, j].min()), 10),
                round(float(values[equivalent, j].max()), 10),
            ]
            if equivalent.any()
            else None
        )
        for j, label in enumerate(labels)
    }
    return {
        "n_candidates": int(len(values)),
        "n_equivalent": int(equivalent.sum()),
        "grid": n_grid,
        "ranges": ranges,
    }
