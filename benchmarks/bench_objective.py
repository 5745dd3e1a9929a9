"""Log-likelihood evaluations per second: pmirl (JAX, jit) against a plain vectorised NumPy
implementation, in the same run, at 1e4, 1e5 and 1e6 decisions (3 modules, 7 actions).

Run: ``python benchmarks/bench_objective.py [--sizes 10000 100000 1000000] [--repeats 5]``
Prints a table; compare the ratio column (both measured here, now), not absolute numbers.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.special import logsumexp

from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective

N_ACTIONS, N_MODULES, POPULATION = 7, 3, 16


def numpy_log_likelihood(theta, distance, present, actions, eta=1.0):
    """The reference: eq. 2.5 with NumPy broadcasting (one instance per module)."""
    rewards, discounts = theta[0::2], theta[1::2]
    q = np.where(present[:, None, :], rewards * discounts**distance, 0.0).sum(-1)
    z = eta * q
    return float((z[np.arange(len(actions)), actions] - logsumexp(z, axis=1)).sum())


def best_rate(fn, repeats: int, evals_per_call: int) -> float:
    fn()  # warm-up (compilation)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return evals_per_call / min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    model = ModularModel(tuple(Module(f"m{i}") for i in range(N_MODULES)))
    rows = []
    for n in args.sizes:
        f = Features(
            rng.uniform(0, 5, (n, N_ACTIONS, N_MODULES)),
            rng.random((n, N_MODULES)) > 0.1,
            np.arange(N_MODULES),
            tuple(model.module_names),
        )
        demos = Demonstrations(f, rng.integers(0, N_ACTIONS, n))
        obj = Objective(model, demos)
        pop = rng.uniform(0.1, 0.9, (POPULATION, model.n_parameters))
        theta = pop[0]
        np_single = best_rate(
            lambda: numpy_log_likelihood(theta, f.distance, f.present, demos.actions),
            args.repeats,
            1,
        )
        np_batch = best_rate(
            lambda: [numpy_log_likelihood(t, f.distance, f.present, demos.actions) for t in pop],
            args.repeats,
            POPULATION,
        )
        jx_single = best_rate(lambda: obj.log_likelihood(theta), args.repeats, 1)
        jx_batch = best_rate(lambda: obj.batch(pop), args.repeats, POPULATION)
        check = abs(
            obj.log_likelihood(theta)
            - numpy_log_likelihood(theta, f.distance, f.present, demos.actions)
        )
        assert check < 1e-6 * n, f"pmirl and the NumPy reference disagree by {check}"
        rows.append((n, "single", jx_single, np_single))
        rows.append((n, f"batch of {POPULATION}", jx_batch, np_batch))
    print(f"{'decisions':>10} | {'mode':>12} | {'pmirl eval/s':>12} | {'numpy eval/s':>12} | ratio")
    print("-" * 66)
    for n, mode, jx, nump in rows:
        print(f"{n:>10} | {mode:>12} | {jx:>12.1f} | {nump:>12.1f} | {jx / nump:5.1f}x")


if __name__ == "__main__":
    main()
