"""What the fitted model says at every decision of a trial: probabilities and module Q values.

For each decision (:func:`pmirl.navigation.decisions.trial_decisions`, the same decisions the
fit used, converted once: :func:`~pmirl.navigation.decisions.remembered_decisions`) the page shows

- the probability of each action under the fitted softmax policy (thesis eq. 2.3), and so the
  probability of the action the human took;
- each module's Q values ``r_m * gamma_m ** d_m(a)`` (eq. 2.2) with the *normalised* reward
  (``sum |r| = 1``), whose sum is the global Q of eq. 2.1; the policy is
  ``softmax(eta * Q)`` with the fit's eta on that scale.
"""

from __future__ import annotations

import numpy as np

from pmirl.data.trial import Trial
from pmirl.model import ModularModel, q_from_arrays
from pmirl.navigation.decisions import NavigationConfig, remembered_decisions


def module_q_values(model: ModularModel, theta: np.ndarray, features) -> tuple[np.ndarray, float]:
    """Per-module Q ``[M, N, A]`` with normalised rewards, and the eta on that scale.

    ``module_q_values(...)[0].sum(axis=0) * eta`` equals ``model.q_values(theta, features)``
    times the model's own eta (the policy's logits).
    """
    theta = model.check_theta(theta)
    f = model.prepare(features)
    rewards, discounts, radii, eta = (np.asarray(a, dtype=np.float64) for a in model.unpack(theta))
    scale = float(np.abs(rewards).sum())
    norm = rewards / scale if scale > 0 else np.zeros_like(rewards)
    per_module = []
    for m in range(len(model.modules)):
        only = np.where(np.arange(norm.size) == m, norm, 0.0)
        per_module.append(
            q_from_arrays(only, discounts, radii, f.distance, f.present, f.module_of, np)
        )
    return np.stack(per_module), float(eta) * scale


def trial_predictions(
    trial: Trial, config: NavigationConfig, model: ModularModel, theta: np.ndarray
) -> dict:
    """The decisions of one trial with the model's view of each.

    Returns:
        ``sample [N]`` (row of the trial), ``human [N]`` (action index taken), ``p [N, A]``
        (policy), ``q [M, N, A]`` (normalised module Q values), ``eta`` (normalised scale),
        ``turn [N]`` (observed turn, degrees), ``heading [N]``
        (compass degrees) and ``report`` (the decisions' counts).
    """
    data, report = remembered_decisions(trial, config)
    if len(data) == 0:
        n_actions = config.actions.n_actions
        return {
            "sample": np.zeros(0, int),
            "human": np.zeros(0, int),
            "p": np.zeros((0, n_actions)),
            "q": np.zeros((len(model.modules), 0, n_actions)),
            "eta": float("nan"),
            "turn": np.zeros(0),
            "heading": np.zeros(0),
            "report": report,
        }
    q, eta = module_q_values(model, theta, data.features)
    return {
        "sample": data.sample,
        "human": data.actions,
        "p": model.policy(theta, data.features),
        "q": q,
        "eta": eta,
        "turn": data.observed_turn_deg,
        "heading": data.heading_deg,
        "report": report,
    }
