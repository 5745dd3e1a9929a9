"""Objective speed: pmirl (float64 and float32; float64 also with the
features read in place, ``layout="shared"``) against a plain jit-compiled JAX function of the
same math and vectorised NumPy, in the same run; single and batched, value and gradient.

The problem: N decisions x 7 actions x 3 modules (one instance each, 10% absent), eta fixed.
The plain JAX function is eq. 2.5 with nothing else: ``Q = sum_m present * r_m * exp(d *
log gamma_m)`` on ``[N, A, M]`` float64, log-sum-exp over actions, the chosen action gathered.
Rates are terms per second (``N * A * M`` distance terms per parameter vector; a population of
P counts P times) and the best of ``--repeats`` calls after a warm-up (compilation).

Run: ``python benchmarks/bench_objective.py [--sizes 10000 100000 1000000] [--repeats 5]``
Compare the ratio columns (all measured here, now), not absolute numbers: the machine may be
shared (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.special import logsumexp

from pmirl._jax import jax, jnp
from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective, reference_log_likelihood

N_ACTIONS, N_MODULES, POPULATION = 7, 3, 16


def numpy_log_likelihood(theta, distance, present, actions, eta=1.0):
    """Eq. 2.5 with NumPy broadcasting (one instance per module)."""
    rewards, discounts = theta[0::2], theta[1::2]
    q = np.where(present[:, None, :], rewards * discounts**distance, 0.0).sum(-1)
    z = eta * q
    return float((z[np.arange(len(actions)), actions] - logsumexp(z, axis=1)).sum())


def plain_log_likelihood(theta, distance, present, actions):
    """Eq. 2.5 as a plain JAX function (to be jit-compiled): the same math, nothing else."""
    rewards, discounts = theta[0::2], theta[1::2]
    q = jnp.sum(present[:, None, :] * rewards * jnp.exp(distance * jnp.log(discounts)), axis=-1)
    chosen = jnp.take_along_axis(q, actions[:, None], axis=1)[:, 0]
    return jnp.sum(chosen - jax.scipy.special.logsumexp(q, axis=1))


PLAIN = {
    "value": jax.jit(plain_log_likelihood),
    "batch value": jax.jit(jax.vmap(plain_log_likelihood, (0, None, None, None))),
    "gradient": jax.jit(jax.value_and_grad(plain_log_likelihood)),
    "batch gradient": jax.jit(
        jax.vmap(jax.value_and_grad(plain_log_likelihood), (0, None, None, None))
    ),
}


def best_time(fn, repeats: int) -> float:
    """Best wall time of ``fn()`` over ``repeats`` calls after one warm-up call."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return min(times)


def problem(n: int, rng):
    """Random features, demonstrations, model and a population of parameter vectors."""
    model = ModularModel(tuple(Module(f"m{i}", discount_bounds=(0.05, 0.95)) for i in range(3)))
    f = Features(
        rng.uniform(0, 5, (n, N_ACTIONS, N_MODULES)),
        rng.random((n, N_MODULES)) > 0.1,
        np.arange(N_MODULES),
        tuple(model.module_names),
    )
    demos = Demonstrations(f, rng.integers(0, N_ACTIONS, n))
    pop = rng.uniform(0.1, 0.9, (POPULATION, model.n_parameters))
    return model, demos, pop


def measure(n: int, repeats: int, rng) -> list[tuple]:
    """Rows ``(n, mode, pmirl64, pmirl32, pmirl64 shared, plain, numpy)`` in terms/s."""
    model, demos, pop = problem(n, rng)
    f = demos.features
    data = tuple(jnp.asarray(a) for a in (f.distance, f.present.astype(float), demos.actions))
    obj64 = Objective(model, demos, layout="copy")
    obj32 = Objective(model, demos, dtype="float32", layout="copy")
    shared = Objective(model, demos, layout="shared")  # the features read in place
    theta = pop[0]
    expected = reference_log_likelihood(model, theta, demos)
    for obj, tol in ((obj64, 1e-10), (obj32, 1e-6), (shared, 1e-10)):
        got = obj.log_likelihood(theta)
        assert abs(got - expected) <= tol * abs(expected), f"{obj.dtype}: {got} vs {expected}"
    assert abs(float(PLAIN["value"](jnp.asarray(theta), *data)) - expected) < 1e-9 * abs(expected)
    calls = {
        "value": (lambda o: o.log_likelihood(theta), PLAIN["value"], theta, 1),
        "batch value": (lambda o: o.batch(pop), PLAIN["batch value"], pop, POPULATION),
        "gradient": (lambda o: o.value_and_grad(theta), PLAIN["gradient"], theta, 1),
        "batch gradient": (
            lambda o: o.batch_value_and_grad(pop),
            PLAIN["batch gradient"],
            pop,
            POPULATION,
        ),
    }
    rows = []
    terms = n * N_ACTIONS * N_MODULES
    for mode, (ours, plain, x, p) in calls.items():
        xj = jnp.asarray(x)
        rates = [best_time(lambda o=o: ours(o), repeats) for o in (obj64, obj32, shared)] + [
            best_time(lambda: plain(xj, *data), repeats)
        ]
        if mode == "value":
            rates.append(
                best_time(
                    lambda: numpy_log_likelihood(theta, f.distance, f.present, demos.actions),
                    repeats,
                )
            )
        elif mode == "batch value":
            rates.append(
                best_time(
                    lambda: [
                        numpy_log_likelihood(t, f.distance, f.present, demos.actions) for t in pop
                    ],
                    repeats,
                )
            )
        else:
            rates.append(None)
        rows.append((n, mode, *[None if t is None else p * terms / t for t in rates]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})")
    rows = [row for n in args.sizes for row in measure(n, args.repeats, rng)]
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    head = (
        "decisions",
        "mode",
        "pmirl f64",
        "pmirl f32",
        "f64 shared",
        "plain JAX",
        "NumPy",
        "f64/JAX",
        "f32/JAX",
        "shared/JAX",
    )
    print("terms/s (decisions x actions x modules x population per second)")
    print(" | ".join(f"{h:>14}" for h in head))
    for n, mode, *rates in rows:
        p64, p32, p64s, plain, _ = rates
        cells = (
            [f"{n:>14}", f"{mode:>14}"]
            + [f"{'-' if v is None else format(v, '.3g'):>14}" for v in rates]
            + [f"{v / plain:>13.2f}x" for v in (p64, p32, p64s)]
        )
        print(" | ".join(cells))


if __name__ == "__main__":
    main()
