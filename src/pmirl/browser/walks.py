"""Agents walking human trials' scenes from the humans' starts: the modular agent and Reflex.

They walk with :func:`pmirl.navigation.simulate.agent_walk_jobs` (as in thesis Figure 4.4): from
the trial's first kept sample with its heading, at the trial's median step, until the end
point or twice the human's number of steps.

- the **modular** agent has the fitted parameters and samples its softmax policy (eq. 2.3),
  seeded;
- the **Reflex** agent (:class:`pmirl.navigation.agents.ReflexAgent`, thesis Table 4.2) goes
  greedily for the nearest target or away from the nearest obstacle, whichever is closer.

All walks of a batch of trials move in lockstep (:func:`pmirl.navigation.lockstep.walk_many`:
one agent call per step for all walks of an agent); each walk is the same, bit for bit, as
when it walks alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from pmirl.data.trial import Trial
from pmirl.navigation.agents import ModularAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.lockstep import walk_many
from pmirl.navigation.simulate import agent_walk_jobs


def trial_walks(
    trials: Sequence[Trial], fitted: Sequence[Any | None], seeds: Sequence[int]
) -> list[tuple[Trial | None, Trial]]:
    """``(modular walk, Reflex walk)`` through each trial's scene, walked together.

    Args:
        trials: the human trials.
        fitted: per trial, its fit (anything with ``model``, ``theta`` and ``config``:
            :class:`pmirl.browser.collect.Fitted`) or None (no modular walk; Reflex walks
            with the default :class:`NavigationConfig`).
        seeds: per trial, the seed of the modular agent's softmax walk.
    """
    reflex, default = ReflexAgent(), NavigationConfig()
    agents: dict[int, ModularAgent] = {}
    batches: dict[NavigationConfig, list[tuple[int, int, Any]]] = {}
    for i, (trial, fit, seed) in enumerate(zip(trials, fitted, seeds, strict=True)):
        config = fit.config if fit is not None else default
        jobs = batches.setdefault(config, [])
        job = agent_walk_jobs(trial, reflex, config, "greedy", [0])[0]
        jobs.append((i, 1, job))
        if fit is not None:
            agent = agents.setdefault(id(fit), ModularAgent(fit.model, fit.theta))
            jobs.append((i, 0, replace(job, agent=agent, sampling="softmax", seed=seed)))
    walked: list[list[Trial | None]] = [[None, None] for _ in trials]
    for config, jobs in batches.items():
        for (i, kind, _), walk in zip(jobs, walk_many([j for *_, j in jobs], config), strict=True):
            walked[i][kind] = walk
    return [(modular, reflex_walk) for modular, reflex_walk in walked]
