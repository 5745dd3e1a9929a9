"""A walking study fitted per subject (or pooled, or per trial) as one object.

:func:`fit_subjects` fits the navigation model (thesis section 4.2) to each group of trials
and returns a :class:`StudyFit`: the fits as a tidy DataFrame (:attr:`StudyFit.frame`, one
row per task, subject, module and parameter, with intervals), predictions and scores on any
trials, a figure, and a JSON file that :meth:`StudyFit.load` reads back into a study that
predicts exactly like the original::

    trials, report = trials_from_frames(samples, objects)
    study = fit_subjects(trials, settings=FitSettings(intervals="hessian"))
    study.frame                      # tidy parameters
    study.score(held_out_trials)     # log likelihood per subject and task
    study.plot().savefig("rewards.png")
    study.save("study.json")
    StudyFit.load("study.json").predict_proba(decisions, task=4, subject="25")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pmirl.data.trial import Trial
from pmirl.features import Demonstrations, Features
from pmirl.fitting import FitResult
from pmirl.fitting.result import (
    SavedAsJson,
    check_saved,
    model_from_dict,
    model_to_dict,
    saved_entries,
)
from pmirl.model import ModularModel
from pmirl.navigation.actions import ActionSet
from pmirl.navigation.decisions import NavigationConfig, NavigationDecisions, decisions
from pmirl.navigation.fit import (
    GROUPINGS,
    FitSettings,
    fit_groups,
    group_trials,
)
from pmirl.report import to_jsonable

STUDY_FORMAT = "pmirl.StudyFit"
STUDY_VERSION = 1
KEY_COLUMNS = {
    "pooled": ("task",),
    "subject": ("task", "subject"),
    "trial": ("task", "subject", "trial"),
}
"""The columns that name a fit, per grouping."""


@dataclass(frozen=True)
class GroupFit:
    """The fit of one group of trials.

    Attributes:
        key: ``task`` and, by grouping, ``subject`` and ``trial``.
        result: the fit.
        n_trials: trials in the group.
        report: the decision counts of the group (``n_samples``, ``n_decisions``, ``excluded``
            and ``flagged`` by reason; :func:`pmirl.navigation.decisions.decisions`).
    """

    key: dict
    result: FitResult
    n_trials: int
    report: dict


def config_to_dict(config: NavigationConfig) -> dict:
    """The navigation settings, JSON-ready (:func:`config_from_dict` inverts it)."""
    return to_jsonable(dataclasses.asdict(config))


def config_from_dict(data: dict) -> NavigationConfig:
    """The :class:`NavigationConfig` of :func:`config_to_dict`.

    Raises:
        ValueError: an unknown setting.
    """
    known = {f.name for f in dataclasses.fields(NavigationConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown navigation setting(s) {unknown}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    if isinstance(values.get("actions"), dict):
        values["actions"] = ActionSet(**values["actions"])
    return NavigationConfig(**values)


def fit_subjects(trials: Sequence[Trial], by: str = "subject", **options: Any) -> StudyFit:
    """Fit the navigation model to each subject's trials of each task (or pooled, or per trial).

    Args:
        trials: walking trials (:func:`pmirl.data.io.read_trials`,
            :func:`pmirl.data.frames.trials_from_frames`).
        by: ``"subject"`` (default), ``"pooled"`` (all subjects together, the thesis's Figure
            4.4) or ``"trial"``.
        options: those of :func:`pmirl.navigation.fit.fit_groups`: ``task`` (one, several,
            None for all), ``config`` (how trajectories become decisions), ``model``,
            ``settings`` (optimizer, L1 weight, seed, likelihood and intervals:
            :class:`FitSettings`; ``intervals="hessian"`` also gives the normalised rewards'
            and eta's intervals by the delta method), ``progress``. Each group is a work unit:
            in an enclosing :func:`pmirl.parallel.cluster` block, they run on its cluster.

    Raises:
        ValueError: an unknown grouping, no trials, or a task without trials.
    """
    study = fit_groups(trials, by, derived=True, **options)
    fits = tuple(GroupFit(g.key, g.result, g.n_trials, g.report) for g in study.groups)
    return StudyFit(
        by=by,
        fits=fits,
        config=study.config,
        model=study.model,
        settings=study.settings,
        wall_time=study.wall_time,
    )


@dataclass(frozen=True)
class StudyFit(SavedAsJson):
    """The fits of a study, one per group (:func:`fit_subjects`).

    Attributes:
        by: the grouping (``"subject"``, ``"pooled"`` or ``"trial"``).
        fits: one :class:`GroupFit` per task and group.
        config: how trajectories became decisions (also used by :meth:`score`).
        model: the model fitted (a group's ``result.model`` may hold modules without data
            fixed, see :attr:`FitResult.not_identified`).
        settings: how each group was fitted (with the interval method and level).
        wall_time: seconds spent fitting.
    """

    by: str
    fits: tuple[GroupFit, ...]
    config: NavigationConfig
    model: ModularModel
    settings: FitSettings
    wall_time: float = 0.0

    def __post_init__(self) -> None:
        if self.by not in GROUPINGS:
            raise ValueError(f"by must be one of {GROUPINGS}, got {self.by!r}")

    @property
    def key_columns(self) -> tuple[str, ...]:
        return KEY_COLUMNS[self.by]

    @property
    def frame(self) -> pd.DataFrame:
        """One row per fit, module and parameter: the key columns, ``n_decisions`` and the
        columns of :meth:`FitResult.to_frame` (value, normalised value, intervals)."""
        parts = []
        for fit in self.fits:
            part = fit.result.to_frame()
            for column in reversed(self.key_columns):
                part.insert(0, column, fit.key[column])
            part.insert(len(self.key_columns), "n_decisions", fit.result.n_decisions)
            parts.append(part)
        return pd.concat(parts, ignore_index=True)

    @property
    def summary(self) -> pd.DataFrame:
        """One row per fit: key, trials, decisions, log likelihood (total and per decision),
        eta, whether the optimizer converged, modules without data."""
        rows = []
        for fit in self.fits:
            r = fit.result
            rows.append(
                {
                    **{c: fit.key[c] for c in self.key_columns},
                    "n_trials": fit.n_trials,
                    "n_decisions": r.n_decisions,
                    "log_likelihood": r.log_likelihood,
                    "mean_log_likelihood": r.mean_log_likelihood,
                    "eta": r.eta,
                    "converged": r.converged,
                    "not_identified": ",".join(getattr(r, "not_identified", ())),
                }
            )
        return pd.DataFrame(rows)

    def _key_of(self, task: int, subject: str | None = None, trial: int | None = None) -> tuple:
        given = {"task": int(task), "subject": subject, "trial": trial}
        missing = [c for c in self.key_columns if given[c] is None]
        if missing:
            raise ValueError(f"a study fitted by {self.by!r} needs {', '.join(missing)}")
        return tuple(str(given[c]) if c == "subject" else int(given[c]) for c in self.key_columns)

    def result(self, task: int, subject: str | None = None, trial: int | None = None) -> FitResult:
        """The fit of one task (and subject, and trial, by grouping).

        Raises:
            KeyError: no such fit (the message lists the fits there are).
        """
        wanted = self._key_of(task, subject, trial)
        for fit in self.fits:
            if tuple(fit.key[c] for c in self.key_columns) == wanted:
                return fit.result
        there = [tuple(f.key[c] for c in self.key_columns) for f in self.fits]
        raise KeyError(
            f"no fit for {dict(zip(self.key_columns, wanted, strict=True))}; fits: {there}"
        )

    def decisions(self, trials: Sequence[Trial]) -> NavigationDecisions:
        """The decisions of ``trials`` with the study's navigation settings."""
        return decisions(list(trials), self.config)[0]

    def predict_proba(
        self,
        data: NavigationDecisions | Demonstrations | Features,
        task: int,
        subject: str | None = None,
        trial: int | None = None,
    ) -> np.ndarray:
        """Action probabilities ``[N, A]`` of one fit's policy (thesis eq. 2.3) on ``data``."""
        if isinstance(data, NavigationDecisions):
            data = data.demos
        features = data.features if isinstance(data, Demonstrations) else data
        return self.result(task, subject, trial).policy(features)

    def score(self, trials: Sequence[Trial]) -> pd.DataFrame:
        """Log likelihood of ``trials`` (e.g. held-out ones) under the fit of their group.

        Returns:
            One row per group of ``trials``: the key, ``n_decisions``, ``log_likelihood``,
            ``mean_log_likelihood`` and ``random_log_likelihood`` (the uniform policy's,
            ``N log(1/A)``, for comparison).

        Raises:
            KeyError: a trial whose group has no fit.
        """
        rows = []
        for key, group in group_trials(trials, self.by):
            demos = self.decisions(group).demos
            ll = float(self.result(**key).decision_log_likelihoods(demos).sum())
            n, a = len(demos), demos.features.n_actions
            rows.append(
                {
                    **key,
                    "n_decisions": n,
                    "log_likelihood": ll,
                    "mean_log_likelihood": ll / n,
                    "random_log_likelihood": n * np.log(1.0 / a),
                }
            )
        return pd.DataFrame(rows)

    def plot(self, parameter: str = "reward"):
        """A figure of one parameter per module: a panel per task, a point (with its interval,
        where computed) per group; rewards are shown normalised (``sum |r| = 1``).

        Returns:
            The matplotlib ``Figure``.
        """
        return plot_parameter(self.frame, parameter, self.key_columns)

    # ----- JSON -----------------------------------------------------------------------------
    def to_json_dict(self) -> dict:
        """Everything of the study, JSON-ready (:meth:`from_json_dict` inverts it)."""
        return to_jsonable(
            {
                "format": STUDY_FORMAT,
                "version": STUDY_VERSION,
                "by": self.by,
                "settings": self.settings.to_dict(),
                "model": model_to_dict(self.model),
                "navigation": config_to_dict(self.config),
                "wall_time": self.wall_time,
                "fits": [
                    {
                        "key": f.key,
                        "n_trials": f.n_trials,
                        "report": f.report,
                        "result": f.result.to_json_dict(),
                    }
                    for f in self.fits
                ],
            }
        )

    @classmethod
    def from_json_dict(cls, data: dict, where: str = "study") -> StudyFit:
        """The study saved by :meth:`to_json_dict` (``where`` names it in errors).

        Raises:
            ValueError: not a saved study, another version, or a missing or invalid entry.
        """
        check_saved(data, STUDY_FORMAT, STUDY_VERSION, where)
        with saved_entries(where):
            fits = tuple(
                GroupFit(
                    key=dict(f["key"]),
                    result=FitResult.from_json_dict(f["result"], where=f"{where}, fit {i}"),
                    n_trials=int(f["n_trials"]),
                    report=dict(f["report"]),
                )
                for i, f in enumerate(data["fits"])
            )
            s = data["settings"]
            return cls(
                by=str(data["by"]),
                fits=fits,
                config=config_from_dict(data["navigation"]),
                model=model_from_dict(data["model"]),
                settings=FitSettings(
                    method=s["method"],
                    l1=float(s["l1"]),
                    random_state=int(s["random_state"]),
                    likelihood=s["likelihood"],
                    options=dict(s["options"]),
                    intervals=s["intervals"],
                    level=float(s["level"]),
                ),
                wall_time=float(data["wall_time"]),
            )


def plot_parameter(frame: pd.DataFrame, parameter: str, key_columns: Sequence[str]):
    """One parameter of a tidy fit frame (:attr:`StudyFit.frame`) per module, a panel per task.

    Each group (the key columns other than ``task``) is one series of points, offset along the
    modules, with its interval as an error bar where one was computed. Rewards are drawn
    normalised (column ``normalized``), the other parameters as fitted (``value``).

    Raises:
        ValueError: ``parameter`` is not in the frame.
    """
    import matplotlib.pyplot as plt

    rows = frame[frame["parameter"] == parameter]
    if rows.empty:
        raise ValueError(
            f"no parameter {parameter!r}; the frame has {sorted(set(frame['parameter']))}"
        )
    column, low, high = (
        ("normalized", "normalized_low", "normalized_high")
        if parameter == "reward"
        else ("value", "low", "high")
    )
    tasks = sorted(rows["task"].unique())
    series = [c for c in key_columns if c != "task"]
    modules = list(dict.fromkeys(rows["module"]))
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks) + 1, 3.2), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        of_task = rows[rows["task"] == task]
        labels = of_task.groupby(series, sort=False) if series else [("all", of_task)]
        groups = list(labels)
        for i, (label, group) in enumerate(groups):
            x = np.array([modules.index(m) for m in group["module"]], dtype=float)
            x += (i - (len(groups) - 1) / 2) * 0.6 / max(len(groups), 1)
            y = group[column].to_numpy()
            err = np.abs(np.stack([y - group[low].to_numpy(), group[high].to_numpy() - y]))
            ax.errorbar(
                x, y, yerr=np.nan_to_num(err), fmt="o", ms=4, capsize=2, label=_label(label)
            )
        ax.set_xticks(range(len(modules)), modules)
        ax.set_title(f"task {task}")
        ax.axhline(0.0, color="0.7", lw=0.8)
    axes[0][0].set_ylabel(f"normalised {parameter}" if parameter == "reward" else parameter)
    if series:
        axes[0][-1].legend(title=", ".join(series), fontsize="small", frameon=False)
    fig.tight_layout()
    return fig


def _label(label) -> str:
    return ", ".join(map(str, label)) if isinstance(label, tuple) else str(label)
