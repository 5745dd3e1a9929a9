"""Study-level speed: many fits one at a time, as one batch, and on Dask with 1 and 2 workers.

The study: ``--fits`` fits of one navigation-sized model (3 modules, reward and discount each,
eta estimated; multi-start L-BFGS, or CMA-ES with ``--method cmaes``) to simulated decisions,
each with its own training weights (the folds x subjects of a study). All measured in this run:

- *serial*: one :func:`pmirl.fitting.fit` after another (how the study loops ran before;
  CMA-ES: pycma);
- *batched*: :func:`pmirl.fitting.batched.fit_all`, one compiled, vectorised L-BFGS (or the
  compiled CMA-ES of :mod:`pmirl.fitting.batched_cmaes`);
- *lockstep* (L-BFGS): :func:`pmirl.fitting.fit_many`, scipy's L-BFGS-B for every fit driven
  together, the evaluations batched (:mod:`pmirl.fitting.lockstep`);
- *Dask, N workers*: :func:`pmirl.parallel.map_units` of the serial fits on a local cluster
  of N single-threaded worker processes (each worker compiles once, in a warm-up unit that is
  not timed).

Run: ``python benchmarks/bench_study.py [--fits 16] [--decisions 2000] [--workers 1 2]
[--method lbfgs|cmaes]`` (``--workers`` with no number: no Dask rows)
Prints fits per second and the load average (the machine may be shared).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pmirl.features import Demonstrations, Features
from pmirl.fitting import fit, fit_many
from pmirl.fitting.batched import fit_all
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective
from pmirl.parallel import FitJob, dask_client, map_units, run_fit_job

MODULES = tuple(Module(n, discount_bounds=(0.1, 0.9)) for n in ("target", "obstacle", "path"))
MODEL = ModularModel(MODULES, estimate_eta=True, eta_max=1000.0)
OPTIONS = {"lbfgs": {"n_starts": 4}, "cmaes": {}}


def simulated(n: int, seed: int) -> Demonstrations:
    """Softmax expert decisions on random geometry (5 actions, 2 objects per module)."""
    rng = np.random.default_rng(seed)
    f = Features(
        rng.uniform(0, 8, (n, 5, 6)),
        rng.random((n, 6)) > 0.1,
        np.repeat(np.arange(3), 2),
        ("target", "obstacle", "path"),
    )
    truth = ModularModel(MODULES, eta=12.0)
    p = truth.policy(truth.pack([0.5, -0.3, 0.2], [0.8, 0.5, 0.9]), f)
    return Demonstrations(f, (p.cumsum(1) > rng.random((n, 1))).argmax(1))


def serial(demos, weights, seeds, method):
    return [
        fit(
            MODEL,
            demos,
            method,
            random_state=s,
            objective=Objective(MODEL, demos, weights=w),
            **OPTIONS[method],
        )
        for w, s in zip(weights, seeds, strict=True)
    ]


def batched(demos, weights, seeds, method):
    return fit_all(
        MODEL, demos, weights, method, random_state=seeds, options=OPTIONS[method], batched=True
    )


def lockstep(demos, weights, seeds, method):
    objectives = [Objective(MODEL, demos, weights=w) for w in weights]
    return fit_many(
        MODEL, [demos] * len(weights), method, random_state=seeds, objectives=objectives,
        **OPTIONS[method],
    )  # fmt: skip


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def dask_rate(jobs: dict, n_workers: int) -> float:
    """Fits per second on a local cluster of ``n_workers`` (after one warm-up unit each)."""
    with dask_client(workers=n_workers) as client:
        warm = {("warm-up", i): next(iter(jobs.values())) for i in range(2 * n_workers)}
        map_units(run_fit_job, warm, client=client)
        _, seconds = timed(lambda: map_units(run_fit_job, jobs, client=client))
    return len(jobs) / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fits", type=int, default=16)
    parser.add_argument("--decisions", type=int, default=2000)
    parser.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    parser.add_argument("--method", choices=sorted(OPTIONS), default="lbfgs")
    args = parser.parse_args()
    method = args.method
    print(f"load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})")
    demos = simulated(args.decisions, 0)
    rng = np.random.default_rng(1)
    weights = [(rng.random(len(demos)) > 0.2).astype(float) for _ in range(args.fits)]
    seeds = list(range(args.fits))
    serial(demos, weights[:1], seeds[:1], method)  # compile
    reference, t_serial = timed(lambda: serial(demos, weights, seeds, method))
    batched(demos, weights, seeds, method)  # compile
    together, t_batched = timed(lambda: batched(demos, weights, seeds, method))
    gap = max(
        abs(a.log_likelihood - b.log_likelihood) for a, b in zip(together, reference, strict=True)
    )
    lockstep(demos, weights, seeds, method)  # compile
    driven, t_lockstep = timed(lambda: lockstep(demos, weights, seeds, method))
    lockstep_gap = max(
        abs(a.log_likelihood - b.log_likelihood) for a, b in zip(driven, reference, strict=True)
    )
    jobs = {
        i: FitJob(MODEL, demos, method=method, weights=w, options=OPTIONS[method])
        for i, w in enumerate(weights)
    }
    rates = {n: dask_rate(jobs, n) for n in args.workers}
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(
        f"{args.fits} {method} fits of {args.decisions} decisions; max |delta LL| against "
        f"serial: batched {gap:.2e}, lockstep {lockstep_gap:.2e}"
    )
    print(f"{'how':>22} | {'fits/s':>8} | vs serial")
    rows = [
        ("serial, in process", args.fits / t_serial),
        ("batched, in process", args.fits / t_batched),
        ("lockstep, in process", args.fits / t_lockstep),
    ]
    rows += [(f"Dask, {n} worker(s)", rate) for n, rate in rates.items()]
    for name, rate in rows:
        print(f"{name:>22} | {rate:>8.2f} | {rate * t_serial / args.fits:6.2f}x")


if __name__ == "__main__":
    main()
