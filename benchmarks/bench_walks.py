"""Agent walks: the array engine (``walk_many``) against one walk at a time (``walk_each``).

The walks are those of Figure 4.5 on a simulated study: for every trial of ``--subjects``
synthetic subjects (``--trials`` per task, tasks 1 to 4), a modular agent with the thesis's
task parameters (``--walks`` softmax walks), the greedy Reflex agent and the random agent (as
many walks as the modular one) walk the trial's scene, the whole task in lockstep. Both
engines walk the same jobs in this run; the table gives walks and steps per second and the
speed-up, and the run checks that every walk is the same, bit for bit (positions, removals,
actions).

Run: ``python benchmarks/bench_walks.py [--subjects 4] [--trials 4] [--walks 2]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pmirl.navigation.agents import ModularAgent, RandomAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.lockstep import walk_each, walk_many
from pmirl.navigation.simulate import (
    THESIS_PARAMETERS,
    agent_walk_jobs,
    simulate_study,
    synthetic_model,
)


def task_jobs(trials, task: int, walks: int) -> list:
    """Figure 4.5's walks of one task: modular (softmax), Reflex (greedy), random."""
    model = synthetic_model()
    p = THESIS_PARAMETERS[task]
    modular = ModularAgent(
        model, model.pack(rewards=p["rewards"], discounts=p["discounts"], eta=60.0)
    )
    agents = ((modular, "softmax", walks), (ReflexAgent(), "greedy", 1))
    agents += ((RandomAgent(), "softmax", walks),)
    jobs, config = [], NavigationConfig()
    for i, human in enumerate(t for t in trials if t.task == task):
        for j, (agent, sampling, n) in enumerate(agents):
            seeds = [1000 * i + 10 * j + s for s in range(n)]
            jobs += agent_walk_jobs(human, agent, config, sampling, seeds, 4.0)
    return jobs


def same(a, b) -> bool:
    return (
        np.array_equal(a.position, b.position)
        and np.array_equal(a.target_removed_at, b.target_removed_at)
        and np.array_equal(a.obstacle_removed_at, b.obstacle_removed_at)
        and np.array_equal(a.meta["actions"], b.meta["actions"])
        and a.meta["return"] == b.meta["return"]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--subjects", type=int, default=4)
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--walks", type=int, default=2)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})")
    trials, _ = simulate_study(n_subjects=args.subjects, n_trials=args.trials, seed=0)
    rows, identical = [], True
    for task in (1, 2, 3, 4):
        jobs = task_jobs(trials, task, args.walks)
        times = {}
        for name, engine in (("walk_each", walk_each), ("walk_many", walk_many)):
            start = time.perf_counter()
            times[name] = (engine(jobs), time.perf_counter() - start)
        identical &= all(
            same(a, b) for a, b in zip(times["walk_each"][0], times["walk_many"][0], strict=True)
        )
        steps = sum(t.meta["n_steps"] for t in times["walk_many"][0])
        rows.append((task, len(jobs), steps, times["walk_each"][1], times["walk_many"][1]))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"every walk the same, bit for bit: {identical}")
    print(
        f"{'task':>4} | {'walks':>6} | {'steps':>7} | {'each s':>7} | {'many s':>7} | "
        f"{'steps/s each':>12} | {'steps/s many':>12} | speed-up"
    )
    for task, n, steps, each, many in rows:
        print(
            f"{task:>4} | {n:>6} | {steps:>7} | {each:>7.2f} | {many:>7.2f} | "
            f"{steps / each:>12.0f} | {steps / many:>12.0f} | {each / many:6.1f}x"
        )
    total = [sum(r[i] for r in rows) for i in (1, 2, 3, 4)]
    print(
        f"{'all':>4} | {total[0]:>6} | {total[1]:>7} | {total[2]:>7.2f} | {total[3]:>7.2f} | "
        f"{total[1] / total[2]:>12.0f} | {total[1] / total[3]:>12.0f} | "
        f"{total[2] / total[3]:6.1f}x"
    )
    if not identical:
        raise SystemExit("the engines' walks differ")


if __name__ == "__main__":
    main()
