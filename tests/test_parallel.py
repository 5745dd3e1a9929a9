"""Work units through Dask: the same results as serial, whatever the workers, after a crash."""

import os
import signal
import threading
import time

import numpy as np
import pytest
from _cluster import local_cluster, on_local_cluster, untimed
from test_fit import MODULES, simulated

distributed = pytest.importorskip("distributed")

from pmirl.model import ModularModel  # noqa: E402
from pmirl.parallel import FitJob, map_units, run_fit_job, unit_seed  # noqa: E402

MODEL = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
OPTIONS = {"cmaes": {"max_evaluations": 600}, "lbfgs": {"n_starts": 2}}


def make_jobs(method):
    """Two subjects x three cross-validation folds."""
    data = simulated(300, seed=7)
    rng = np.random.default_rng(0)
    folds = rng.integers(0, 3, len(data))
    return {
        ("subject", i, fold): FitJob(
            MODEL,
            data,
            weights=(folds != fold).astype(float),
            method=method,
            options=OPTIONS[method],
        )
        for i in range(2)
        for fold in range(3)
    }


def same(a, b):
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_array_equal(a[k].params, b[k].params)
        assert a[k].log_likelihood == b[k].log_likelihood


def test_unit_seed_depends_on_key_and_seed_only():
    assert unit_seed(3, ("s1", 2)) == unit_seed(3, ("s1", 2))
    seeds = {unit_seed(s, k) for s in (0, 1) for k in ("a", "b", ("a", 1))}
    assert len(seeds) == 6


def test_dask_equals_serial_whatever_order_and_workers():
    # L-BFGS: its starts come from a local Generator. (pycma seeds NumPy's global RNG, so
    # CMA-ES units need one thread per worker process, as on the default local cluster.)
    jobs = make_jobs("lbfgs")
    serial = map_units(run_fit_job, jobs, seed=5, workers=1)
    # the same fold of subjects 0 and 1 differ only by their seed: seeds are per unit
    assert serial[("subject", 0, 0)].log_likelihood != serial[("subject", 1, 0)].log_likelihood
    reversed_jobs = dict(reversed(list(jobs.items())))
    with distributed.Client(
        processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None
    ) as client:
        threaded = map_units(run_fit_job, reversed_jobs, seed=5, client=client)
    same({k: threaded[k] for k in jobs}, serial)
    assert list(threaded) == list(reversed_jobs)


def _kill_one_worker_when_busy(client, killed):
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            pids = client.run(os.getpid, workers=[busy[0]])
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])
            return
        time.sleep(0.2)


@pytest.mark.slow
def test_killed_worker_loses_nothing():
    jobs = make_jobs("cmaes")
    serial = map_units(run_fit_job, jobs, seed=11, workers=1)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        killed = []
        killer = threading.Thread(target=_kill_one_worker_when_busy, args=(client, killed))
        killer.start()
        result = map_units(run_fit_job, jobs, seed=11, client=client)
        killer.join()
    assert killed, "no worker was busy, none was killed"
    same(result, serial)


def test_evaluate_study_on_a_dask_scheduler_equals_in_process():
    from pmirl.navigation.evaluate import EvalSettings, evaluate_study
    from pmirl.navigation.simulate import simulate_study

    trials, _ = simulate_study(tasks=(2, 3), n_subjects=1, n_trials=3, seed=3, max_steps=40)
    fast = {"n_starts": 1}
    settings = EvalSettings(2, method="lbfgs", importance=False, options=fast, cv_options=fast)
    here = evaluate_study(trials, settings=settings)
    with local_cluster() as cluster:
        there = evaluate_study(trials, settings=settings, scheduler=cluster.scheduler_address)
    assert list(there["tasks"]) == ["2", "3"]
    assert untimed(there["tasks"]) == untimed(here["tasks"])


def test_map_units_runs_in_this_process_by_default_and_in_a_one_worker_block():
    from pmirl import parallel

    calls = []  # a closure: it could not be sent to a Dask worker

    def unit(value, seed):
        calls.append(value)
        return value * 2

    assert map_units(unit, {"a": 1, "b": 2}) == {"a": 2, "b": 4}
    with parallel.cluster(workers=1) as client:
        assert client is None and parallel.active_client() is None
        assert map_units(unit, {"c": 3}) == {"c": 6}
    assert calls == [1, 2, 3]


def test_study_loops_in_a_cluster_block_equal_serial():
    """fit_subjects, fit_study and the pooled task fits on a real 2-worker cluster (through
    ``parallel.cluster``) give the same fits as in this process."""
    from pmirl import parallel
    from pmirl.navigation.fit import FitSettings, fit_study, fit_tasks
    from pmirl.navigation.simulate import simulate_study
    from pmirl.navigation.study import fit_subjects

    trials, _ = simulate_study(tasks=(2, 3), n_subjects=2, n_trials=2, seed=3, max_steps=40)
    settings = FitSettings("lbfgs", random_state=4, options={"n_starts": 1})

    def run_all():
        return (
            fit_subjects(trials, settings=settings).frame,
            fit_study(trials, by="subject", settings=settings)["fits"],
            {t: f.theta for t, f in fit_tasks(trials, [2, 3], settings=settings).items()},
        )

    here = run_all()
    with on_local_cluster() as client:
        assert parallel.active_client() is client
        with distributed.get_task_stream(client) as stream:
            there = run_all()
    assert parallel.active_client() is None
    assert len(stream.data) == 4 + 4 + 2  # every group and task was a unit on the cluster
    assert there[0].equals(here[0])
    assert untimed(there[1]) == untimed(here[1])
    assert list(there[2]) == [2, 3]
    for task in (2, 3):
        np.testing.assert_array_equal(there[2][task], here[2][task])


def _double(unit, seed, advance=None):
    if advance is not None:
        advance(unit)  # in this process the unit advances the bar itself
    return unit * 2


def test_progress_steps_are_the_same_in_process_and_on_a_cluster():
    counted = []

    def advance(n=1, description=None):
        counted.append(n)

    units = {"a": 1, "b": 3}
    assert map_units(_double, units, advance=advance, steps=units) == {"a": 2, "b": 6}
    assert counted == [1, 3]
    counted.clear()
    with distributed.Client(
        processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None
    ) as client:
        done = map_units(_double, units, client=client, advance=advance, steps=units)
    assert done == {"a": 2, "b": 6}
    assert sorted(counted) == [1, 3]  # each unit's steps once it finished


def test_map_units_threads_run_the_units_side_by_side_in_this_process():
    """``threads=2``: both units wait for each other (only possible on two threads), the
    results and seeds are those of one after another, ``advance()`` once per unit."""
    barrier = threading.Barrier(2, timeout=30)
    ticks = []

    def unit(value, seed):
        barrier.wait()
        return value, seed, threading.get_ident()

    units = {"a": 1, "b": 2}
    done = map_units(unit, units, seed=3, threads=2, advance=lambda: ticks.append(1))
    assert list(done) == ["a", "b"] and ticks == [1, 1]
    assert [(v, s) for v, s, _ in done.values()] == [(1, unit_seed(3, "a")), (2, unit_seed(3, "b"))]
    assert len({ident for _, _, ident in done.values()}) == 2


def test_map_units_threads_with_steps_let_each_unit_advance_the_bar():
    barrier = threading.Barrier(2, timeout=30)
    counted = []

    def unit(value, seed, advance):
        barrier.wait()
        advance(value)
        return value * 2

    units = {"a": 1, "b": 3}
    done = map_units(unit, units, advance=counted.append, steps=units, threads=2)
    assert done == {"a": 2, "b": 6}
    assert sorted(counted) == [1, 3]


def test_map_units_runs_one_unit_after_another_by_default():
    running = []

    def unit(value, seed):
        running.append(value)
        assert len(running) == 1, "two units ran at once"
        running.remove(value)
        return threading.get_ident()

    assert set(map_units(unit, {"a": 1, "b": 2}).values()) == {threading.get_ident()}


def test_map_units_in_processes_equals_one_process_and_advances_every_step():
    """processes=2: half the units in a started process (pmirl._spawn), the same results in
    the units' order, every unit's progress steps counted."""
    jobs = make_jobs("lbfgs")
    serial = map_units(run_fit_job, jobs, seed=5)
    ticks = []
    costs = {k: 1.0 + k[2] for k in jobs}  # uneven: the shares are balanced by cost
    split = map_units(
        run_fit_job, jobs, seed=5, processes=2, costs=costs, advance=lambda n=1: ticks.append(n)
    )
    same(split, serial)
    assert ticks == [1] * len(jobs)  # the started share's units too, one by one as they end


@pytest.mark.parametrize(
    "method, fast",
    [("lbfgs", {"n_starts": 1}), ("cmaes", {"restarts": 1, "max_evaluations": 600})],
)  # CMA-ES with restarts: one fit after another in each process (pycma reseeds NumPy's global)
def test_evaluate_study_in_processes_equals_one_process(method, fast):
    from pmirl.navigation.evaluate import EvalSettings, evaluate_study
    from pmirl.navigation.simulate import simulate_study

    trials, _ = simulate_study(tasks=(2, 3), n_subjects=1, n_trials=3, seed=3, max_steps=40)
    settings = EvalSettings(
        2, method=method, cv_method=method, importance=False, options=fast, cv_options=fast
    )
    here = evaluate_study(trials, settings=settings, processes=1)
    split = evaluate_study(trials, settings=settings, processes=2)
    assert untimed(split["tasks"]) == untimed(here["tasks"])


def test_a_share_whose_process_dies_runs_here_with_a_warning(monkeypatch):
    from concurrent.futures import Future

    from pmirl import _spawn

    def dead(*_args, **_kwargs):
        future = Future()
        future.set_exception(_spawn.SpawnError("the process of unit_share exited with -9"))
        return future

    monkeypatch.setattr(_spawn, "spawned", dead)
    jobs = make_jobs("lbfgs")
    with pytest.warns(UserWarning, match="exited with -9; running its 3 units here"):
        split = map_units(run_fit_job, jobs, seed=5, processes=2)
    same(split, map_units(run_fit_job, jobs, seed=5))


def test_shares_balance_costs_and_keep_each_share_in_order():
    from pmirl.parallel import shares

    assert shares([5.0, 1.0, 1.0, 3.0], 2) == [[0], [1, 2, 3]]
    assert shares([1.0] * 5, 2) == [[0, 2, 4], [1, 3]]
    assert shares([1.0, 2.0], 4) == [[1], [0]]  # no empty shares
    assert shares([], 3) == []
    with pytest.raises(ValueError, match="processes must be >= 1"):
        shares([1.0], 0)
