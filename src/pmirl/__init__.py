"""pmirl: parameterized modular inverse reinforcement learning (Shun Zhang, 2015).

Explain behaviour as the sum of a few sub-task modules and recover, from (state, action)
samples, each module's reward, discount (and radius) and the agent's confidence eta.

Pipeline: data (:mod:`pmirl.data`) -> features (:mod:`pmirl.features`; the domains
:mod:`pmirl.navigation`, :mod:`pmirl.gridworld`)
-> model (:mod:`pmirl.model`) -> objective (:mod:`pmirl.objective`) -> fit (:mod:`pmirl.fitting`)
-> evaluate (:mod:`pmirl.metrics`, :mod:`pmirl.navigation.evaluate`).
"""

from pmirl import _jax  # noqa: F401  (enables float64 in JAX before anything else)
from pmirl.features import Demonstrations, Features
from pmirl.fitting import FitResult, fit
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective, log_likelihood

__version__ = "0.1.0"


def __getattr__(name: str):
    """``pmirl.ModularIRL`` loads on first use: its scikit-learn base (with pandas) takes ~0.4 s
    to import, which every command would otherwise pay at start-up."""
    if name == "ModularIRL":
        from pmirl.estimator import ModularIRL

        return ModularIRL
    raise AttributeError(f"module 'pmirl' has no attribute {name!r}")


ENVIRONMENTS = {
    "pmirl/Gridworld-v0": "pmirl.gridworld.env:GridworldEnv",
    "pmirl/Navigation-v0": "pmirl.navigation.env:NavigationEnv",
}
"""Gymnasium ids registered by ``import pmirl`` (the classes load on first ``gym.make``)."""


def _register_environments() -> None:
    import gymnasium as gym

    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


_register_environments()

__all__ = [
    "Demonstrations",
    "Features",
    "FitResult",
    "ModularIRL",
    "ModularModel",
    "Module",
    "Objective",
    "fit",
    "log_likelihood",
    "__version__",
]
