"""Fits in threads (pmirl.fitting.pool): the same results as one after another, in order."""

import threading

import cma
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from pmirl._threads import single_threaded_blas
from pmirl.features import Demonstrations, Features
from pmirl.fitting import fit
from pmirl.fitting.cmaes import _cma_options
from pmirl.fitting.pool import THREADS_ENV, default_threads, thread_map, thread_safe
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective

MODEL = ModularModel((Module("a"), Module("b")), estimate_eta=True, eta_max=20.0)


def _demos(seed: int, n: int = 150) -> Demonstrations:
    rng = np.random.default_rng(seed)
    f = Features(rng.uniform(0, 4, (n, 5, 2)), rng.random((n, 2)) < 0.9, np.arange(2), ("a", "b"))
    theta = MODEL.pack(np.array([1.0, -0.5]), np.array([0.7, 0.4]), eta=4.0)
    q = MODEL.q_values(theta, f)
    p = np.exp(q - q.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    actions = np.array([rng.choice(5, p=row) for row in p])
    return Demonstrations(f, actions)


DATA = [_demos(s) for s in range(4)]


def _fit(job):
    method, i = job
    options = {"n_starts": 2} if method == "lbfgs" else {"max_evaluations": 600}
    return fit(MODEL, DATA[i], method=method, random_state=i, **options)


@pytest.mark.parametrize("method", ["lbfgs", "cmaes"])
def test_threads_give_the_serial_results_in_order(method):
    jobs = [(method, i) for i in range(4)]
    serial = thread_map(_fit, jobs, threads=1)
    threaded = thread_map(_fit, jobs, threads=3)
    for a, b in zip(serial, threaded, strict=True):
        assert np.array_equal(a.params, b.params)
        assert a.log_likelihood == b.log_likelihood


def test_cmaes_does_not_use_numpy_global_generator():
    first = _fit(("cmaes", 1))
    np.random.seed(12345)
    np.random.standard_normal(17)  # another user of the global generator in between
    second = _fit(("cmaes", 1))
    assert np.array_equal(first.params, second.params)


def test_cmaes_own_generator_is_pycma_seeded_stream():
    """Without restarts our options give the same search as pycma's seeded global generator."""

    def sphere(x):
        return float(np.sum((np.asarray(x) - 0.3) ** 2))

    ours = _cma_options(4, False, 400, 1e-12, None, restarts=0)
    legacy = {k: v for k, v in ours.items() if k != "randn"} | {"seed": 5}
    a = cma.fmin2(sphere, [0.5, 0.5, 0.5], 0.2, options=ours)[1]
    b = cma.fmin2(sphere, [0.5, 0.5, 0.5], 0.2, options=legacy)[1]
    assert np.array_equal(a.result.xbest, b.result.xbest)
    assert a.result.evaluations == b.result.evaluations
    assert "randn" not in _cma_options(4, False, 400, 1e-12, None, restarts=2)


def test_thread_safe_methods():
    assert thread_safe("lbfgs")
    assert thread_safe("cmaes")
    assert not thread_safe("cmaes", restarts=1)


def test_thread_map_order_errors_and_progress():
    done = []
    assert thread_map(lambda x: x * x, range(7), threads=2, done=lambda: done.append(1)) == [
        x * x for x in range(7)
    ]
    assert len(done) == 7
    with pytest.raises(ValueError, match="threads"):
        thread_map(abs, [1, 2], threads=0)

    def boom(x):
        raise RuntimeError(f"unit {x}")

    with pytest.raises(RuntimeError, match="unit"):
        thread_map(boom, [1, 2], threads=2)


def test_default_threads_from_environment():
    assert default_threads({THREADS_ENV: "3"}) == 3
    assert default_threads({}) >= 1
    for bad in ("0", "-1", "two"):
        with pytest.raises(ValueError, match=THREADS_ENV):
            default_threads({THREADS_ENV: bad})


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_single_threaded_blas_is_counted_across_threads():
    if not _blas_threads():
        pytest.skip("no BLAS library seen by threadpoolctl")
    before = _blas_threads()
    inside, gate = [], threading.Barrier(2)

    @single_threaded_blas
    def hold():
        gate.wait(timeout=30)  # both threads inside at once
        inside.append(_blas_threads())
        gate.wait(timeout=30)  # neither leaves before both looked
        return True

    assert thread_map(lambda _: hold(), range(2), threads=2) == [True, True]
    assert all(set(seen) == {1} for seen in inside)
    assert _blas_threads() == before


def test_objective_calls_from_threads_agree():
    objective = Objective(MODEL, DATA[0])
    thetas = [MODEL.bounds.mean(axis=1) * s for s in (0.2, 0.5, 0.9)]
    serial = [objective.value_and_grad(t) for t in thetas]
    threaded = thread_map(objective.value_and_grad, thetas, threads=3)
    for (v1, g1), (v2, g2) in zip(serial, threaded, strict=True):
        assert v1 == v2
        assert np.array_equal(g1, g2)


def test_default_processes_from_environment_and_size():
    from pmirl.fitting.pool import PROCESSES_ENV, default_processes

    assert default_processes(4, large=False, environ={}) == 1
    assert default_processes(4, large=True, environ={THREADS_ENV: "3"}) == 3
    assert default_processes(2, large=True, environ={THREADS_ENV: "3"}) == 2  # at most the units
    assert default_processes(4, large=True, environ={THREADS_ENV: "1"}) == 1
    assert default_processes(4, large=False, environ={PROCESSES_ENV: "2"}) == 2
    for bad in ("0", "two"):
        with pytest.raises(ValueError, match=PROCESSES_ENV):
            default_processes(4, large=True, environ={PROCESSES_ENV: bad})
