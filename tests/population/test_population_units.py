"""NUTS chains as Dask work units: the same posterior in this process and on any cluster."""

import numpy as np
import pytest

from pmirl import parallel
from pmirl.population.infer import Sampler, infer


def test_chain_units_give_the_same_posterior_whatever_the_workers(small_population):
    distributed = pytest.importorskip("distributed")
    data, model, _ = small_population
    sampler = Sampler(chains=2, warmup=40, draws=30, seed=7, chain_method="units")
    here = infer(data, model, sampler=sampler, warn=False)
    with (
        distributed.LocalCluster(
            processes=False, n_workers=2, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
        parallel.cluster(client=client),
    ):
        there = infer(data, model, sampler=sampler, warn=False)
    for name in ("mu", "tau", "subject_theta"):
        np.testing.assert_array_equal(
            here.idata.posterior[name].values, there.idata.posterior[name].values
        )
    chains = here.idata.posterior["mu"].values
    assert chains.shape[:2] == (2, 30)
    assert not np.array_equal(chains[0], chains[1])  # each chain its own seed
