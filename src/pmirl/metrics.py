"""Evaluation metrics: policy agreement, angular difference, log likelihood, hits."""

from __future__ import annotations

import numpy as np


def best_action_sets(q: np.ndarray, atol: float = 1e-9) -> np.ndarray:
    """Bool ``[N, A]``: the actions whose Q is within ``atol`` (relative to the row's scale)
    of the row's maximum, i.e. the set of optimal actions with ties."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"Q must have shape [N, A], got {q.shape}")
    top = q.max(axis=1, keepdims=True)
    scale = np.maximum(np.abs(q).max(axis=1, keepdims=True), 1.0)
    return q >= top - atol * scale


def greedy_actions(q: np.ndarray) -> np.ndarray:
    """Argmax action per row, ties broken deterministically (lowest index)."""
    return np.asarray(q).argmax(axis=1)


def policy_agreement(q_true: np.ndarray, q_fit: np.ndarray, atol: float = 1e-9) -> float:
    """Share of states where the fitted model's best action is among the true best actions.

    The fitted model's choice is its argmax (lowest index on ties); it agrees when that action
    is in the true optimal set (ties in the true Q count as agreement for any of them).
    """
    q_true, q_fit = np.asarray(q_true), np.asarray(q_fit)
    if q_true.shape != q_fit.shape:
        raise ValueError(f"Q shapes differ: {q_true.shape} vs {q_fit.shape}")
    best = best_action_sets(q_true, atol)
    chosen = greedy_actions(q_fit)
    return float(best[np.arange(len(chosen)), chosen].mean())


def angular_difference_deg(a_deg, b_deg) -> np.ndarray:
    """Absolute angle between two directions in degrees, in [0, 180]."""
    d = np.mod(np.asarray(a_deg, dtype=np.float64) - np.asarray(b_deg, dtype=np.float64), 360.0)
    return np.minimum(d, 360.0 - d)


def log_likelihood_of_actions(probabilities: np.ndarray, actions: np.ndarray) -> float:
    """Sum of log probabilities of the chosen actions under a policy ``[N, A]``."""
    p = np.asarray(probabilities, dtype=np.float64)
    actions = np.asarray(actions, dtype=np.int64)
    if p.ndim != 2 or actions.shape != (p.shape[0],):
        raise ValueError(
            f"need probabilities [N, A] and actions [N], got {p.shape}, {actions.shape}"
        )
    chosen = p[np.arange(len(actions)), actions]
    with np.errstate(divide="ignore"):
        return float(np.log(chosen).sum())
