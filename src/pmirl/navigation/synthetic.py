"""The settings of a synthetic walking study: its size and the spread of its subjects.

The parameter recovery, the rules' model recovery and the population calibration all simulate a
study (:func:`pmirl.navigation.simulate.simulate_study`): so many subjects walking so many fresh
scenes per task, each walk stopped after so many steps (:class:`StudySize`), the subjects'
rewards, discounts and confidence scattered around the thesis's Figure 4.4 values
(:class:`SubjectSpread`, :meth:`pmirl.navigation.simulate.SyntheticSubject.draw`). These settings
travel together, so they are one dataclass each instead of fields repeated in every config.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from pmirl.data.trial import Trial
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.simulate import simulate_study


@dataclass(frozen=True)
class SubjectSpread:
    """Between-subject spread around the thesis's parameters.

    Attributes:
        reward: sd of the Gaussian noise on each normalised reward (signs kept).
        discount: sd of the noise on each discount (clipped to [0.05, 0.95]).
        eta: sd of ``log eta`` (eta times ``exp(N(0, eta))``).
    """

    reward: float = 0.05
    discount: float = 0.05
    eta: float = 0.2

    def __post_init__(self) -> None:
        for name in ("reward", "discount", "eta"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SubjectSpread: {name} must be >= 0, got {getattr(self, name)}")

    def draw_options(self) -> dict[str, float]:
        """The jitter arguments of :meth:`pmirl.navigation.simulate.SyntheticSubject.draw`."""
        return {
            "reward_jitter": self.reward,
            "discount_jitter": self.discount,
            "eta_jitter": self.eta,
        }


@dataclass(frozen=True)
class StudySize:
    """How large a synthetic study is.

    Attributes:
        n_subjects: synthetic subjects.
        n_trials: walks per subject and task, each through a fresh scene.
        max_steps: steps before a walk gives up.
    """

    n_subjects: int = 8
    n_trials: int = 8
    max_steps: int = 500

    def __post_init__(self) -> None:
        for name in ("n_subjects", "n_trials", "max_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"StudySize: {name} must be >= 1, got {getattr(self, name)}")

    def simulate(
        self,
        tasks: int | Iterable[int],
        seed: int,
        navigation: NavigationConfig | None = None,
        spread: SubjectSpread | None = None,
        **options: Any,
    ) -> tuple[list[Trial], dict[str, Any]]:
        """The study's walks and truth (:func:`pmirl.navigation.simulate.simulate_study`).

        Args:
            tasks: a task number or several.
            seed: the study's seed (subjects, scenes, walks).
            navigation: the walkers' feature settings.
            spread: the subjects' spread (None: :meth:`SyntheticSubject.draw`'s defaults).
            **options: further :func:`simulate_study` arguments (``sampling``, ...).
        """
        return simulate_study(
            tasks,
            self.n_subjects,
            self.n_trials,
            seed,
            config=navigation,
            max_steps=self.max_steps,
            subject_options=spread.draw_options() if spread is not None else None,
            **options,
        )
