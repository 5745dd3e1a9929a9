"""The package's public surface."""

import numpy as np


def test_import_pmirl_registers_the_environments():
    import gymnasium as gym

    import pmirl

    for env_id in pmirl.ENVIRONMENTS:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        env.close()


def test_public_names_and_float64():
    import pmirl
    from pmirl._jax import jnp

    for name in pmirl.__all__:
        assert hasattr(pmirl, name), name
    assert jnp.asarray(np.float64(1.0)).dtype == jnp.float64
