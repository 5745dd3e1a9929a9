"""Agents walking human trials' scenes from the humans' starts: the modular agent and Reflex.

They walk with :func:`pmirl.navigation.simulate.agent_walk_jobs` (as in thesis Figure 4.4): from
the trial's first kept sample with its heading, at the trial's median step, until the end
point or twice the human's number of steps.

- the **modular** agent has the fitted parameters and samples its softmax policy (eq. 2.3),
  seeded;
- the **Reflex** agent (:class:`pmirl.navigation.agents.ReflexAgent`, thesis Table 4.2) goes
  greedily for the nearest target or away from the nearest obstacle, whichever is closer.

A walk already stored under the job's key (:mod:`pmirl.navigation.walk_store`: Figure 4.5
stores the first walk of each agent through each trial) is shown instead of walked: the same
agent with the same parameters through the same scene with the same step and limit. A stored
softmax walk has Figure 4.5's seed, not the page's; a greedy walk is the same either way.

The others walk in lockstep (:func:`pmirl.navigation.lockstep.walk_many`: one agent call per
step for all walks of an agent); each walk is the same, bit for bit, as when it walks alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from pmirl.data.trial import Trial
from pmirl.navigation.agents import ModularAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.lockstep import walk_many
from pmirl.navigation.simulate import agent_walk_jobs
from pmirl.navigation.walk_store import walk_key


def trial_walks(
    trials: Sequence[Trial],
    fitted: Sequence[Any | None],
    seeds: Sequence[int],
    stored: Mapping[str, np.ndarray] | None = None,
) -> tuple[list[tuple[np.ndarray | None, np.ndarray]], int]:
    """``(modular walk, Reflex walk)`` positions ``[T, 2]`` through each trial's scene, and
    how many of the walks were found in ``stored``.

    Args:
        trials: the human trials.
        fitted: per trial, its fit (anything with ``model``, ``theta`` and ``config``:
            :class:`pmirl.browser.collect.Fitted`) or None (no modular walk; Reflex walks
            with the default :class:`NavigationConfig`).
        seeds: per trial, the seed of the modular agent's softmax walk.
        stored: walks by :func:`pmirl.navigation.walk_store.walk_key` (from
            :func:`~pmirl.navigation.walk_store.load_walks`); those found are not walked.
    """
    stored = stored or {}
    reflex, default = ReflexAgent(), NavigationConfig()
    agents: dict[int, ModularAgent] = {}
    batches: dict[NavigationConfig, list[tuple[int, int, Any]]] = {}
    walked: list[list[np.ndarray | None]] = [[None, None] for _ in trials]
    found = 0
    for i, (trial, fit, seed) in enumerate(zip(trials, fitted, seeds, strict=True)):
        config = fit.config if fit is not None else default
        job = agent_walk_jobs(trial, reflex, config, "greedy", [0])[0]
        jobs = [(1, job)]
        if fit is not None:
            agent = agents.setdefault(id(fit), ModularAgent(fit.model, fit.theta))
            jobs.append((0, replace(job, agent=agent, sampling="softmax", seed=seed)))
        for kind, one in jobs:
            key = walk_key(one, config) if stored else None
            if key in stored:
                walked[i][kind] = stored[key]
                found += 1
            else:
                batches.setdefault(config, []).append((i, kind, one))
    for config, jobs in batches.items():
        for (i, kind, _), walk in zip(jobs, walk_many([j for *_, j in jobs], config), strict=True):
            walked[i][kind] = walk.position
    return [(modular, reflex_walk) for modular, reflex_walk in walked], found
