"""Slow, obviously correct loop versions of the model, used to test the vectorised code."""

from __future__ import annotations

import math

import numpy as np


def loop_q(rewards, discounts, radii, distance, present, module_of, objects):
    """Q[n, a] by explicit loops, with "nearest"/"sum" handled per module."""
    n_dec, n_act, n_obj = distance.shape
    q = np.zeros((n_dec, n_act))
    for n in range(n_dec):
        for a in range(n_act):
            total = 0.0
            for m in range(len(rewards)):
                ks = [k for k in range(n_obj) if module_of[k] == m and present[n, k]]
                if not ks:
                    continue
                if objects[m] == "nearest":
                    ks = [min(ks, key=lambda k: distance[n, a, k])]
                for k in ks:
                    excess = max(0.0, distance[n, a, k] - radii[m])
                    total += rewards[m] * (discounts[m] ** excess)
            q[n, a] = total
    return q


def loop_log_likelihood(q, actions, eta):
    total = 0.0
    for n in range(q.shape[0]):
        denom = sum(math.exp(eta * q[n, b]) for b in range(q.shape[1]))
        total += eta * q[n, actions[n]] - math.log(denom)
    return total
