"""NUTS chains as Dask work units: the same posterior in this process and on any cluster."""

import numpy as np
from _cluster import on_local_cluster

from pmirl.population.infer import Sampler, infer


def test_chain_units_give_the_same_posterior_whatever_the_workers(small_population):
    data, model, _ = small_population
    sampler = Sampler(chains=2, warmup=40, draws=30, seed=7, chain_method="units")
    here = infer(data, model, sampler=sampler, warn=False)
    with on_local_cluster():
        there = infer(data, model, sampler=sampler, warn=False)
    for name in ("mu", "tau", "subject_theta"):
        np.testing.assert_array_equal(
            here.idata.posterior[name].values, there.idata.posterior[name].values
        )
    chains = here.idata.posterior["mu"].values
    assert chains.shape[:2] == (2, 30)
    assert not np.array_equal(chains[0], chains[1])  # each chain its own seed
