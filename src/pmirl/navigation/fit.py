"""Fitting the modular model to walking decisions (thesis section 4.2, Figure 4.4).

The navigation model has three modules, ``[target, obstacle, path]`` (the thesis's order), each
with a reward and a discount (thesis eq. 2.2) and optionally a radius, and the confidence eta of
the softmax policy (eq. 2.3). Fits maximise eq. 2.5 (eq. 2.7 with an L1 weight) with CMA-ES
(the thesis's optimizer) or multi-start L-BFGS-B, and report the normalised rewards (absolute
values sum to 1), the discounts, radii and eta.

Fits are made per task, on the decisions of

- ``by="pooled"``: all subjects together (the thesis's Figure 4.4 and Table 4.2);
- ``by="subject"``: each subject separately;
- ``by="trial"``: each trial separately (few decisions: expect poorly determined parameters).

Compilation is reused (JAX compiles once per model and array shape):
:class:`pmirl.objective.Objective` pads the decisions to a size bucket and weights each
decision (0 for padding or for the held-out decisions of a cross-validation fold), so every
fold of a task, and every trial of a per-trial study, runs on one compiled function.

Two likelihood conventions (see :func:`thesis_log_likelihood`):

- *honest*: eta estimated together with the rewards (``estimate_eta=True``): the likelihood of
  the fitted policy;
- *thesis*: the normalised rewards with eta = 1, which is how the thesis's Table 4.2 log
  likelihoods appear to be computed: Q differences between actions are then a fraction of a
  unit and every agent looks nearly random.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from pmirl._threads import single_threaded_blas
from pmirl.data.trial import Trial
from pmirl.features import Demonstrations, Features
from pmirl.fitting import INTERVAL_METHODS, METHODS, FitResult, fit, fit_many
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.navigation.agents import ModularAgent
from pmirl.navigation.decisions import NavigationConfig, NavigationDecisions, decisions
from pmirl.navigation.scenes import subject_key
from pmirl.objective import Objective
from pmirl.report import fmt, to_jsonable
from pmirl.softmax import per_decision_log_likelihood
from pmirl.thesis import DISCOUNT_BOUNDS as THESIS_DISCOUNT_BOUNDS
from pmirl.thesis import MODULE_NAMES

GROUPINGS = ("pooled", "subject", "trial")
WEIGHT_NAMES = tuple(f"{m}.weight" for m in MODULE_NAMES)
"""Names of the normalised rewards ("weights"), as
:func:`pmirl.fitting.intervals.derived_intervals` reports them."""
DISCOUNT_NAMES = tuple(f"{m}.discount" for m in MODULE_NAMES)
"""Names of the discounts of the navigation model."""
LIKELIHOODS = ("honest", "thesis")
DEFAULT_ETA_MAX = 1000.0
DEFAULT_RADIUS_BOUNDS = (0.0, 1.0)

DEFAULT_OPTIONS: dict[str, dict] = {
    "cmaes": {"restarts": 0, "sigma0": 0.3, "max_evaluations": 20_000},
    "lbfgs": {"n_starts": 4},
}
"""Optimizer settings used unless overridden (CMA-ES: one run; L-BFGS: 4 starts). With the
thesis's discount bounds both reach the same optimum on the real data (docs/table-4.2.md)."""


# ----- the model ---------------------------------------------------------------------------


def navigation_model(
    estimate_eta: bool = True,
    radius: bool = False,
    modules: Sequence[str] = MODULE_NAMES,
    eta: float = 1.0,
    eta_max: float = DEFAULT_ETA_MAX,
    reward_bounds: tuple[float, float] = (-1.0, 1.0),
    discount_bounds: tuple[float, float] = THESIS_DISCOUNT_BOUNDS,
    radius_bounds: tuple[float, float] = DEFAULT_RADIUS_BOUNDS,
    objects: str = "nearest",
) -> ModularModel:
    """The modular model of the walking task: one module per name (thesis section 4.2).

    Args:
        estimate_eta: fit eta together with the rewards (scaled rewards, see
            :class:`pmirl.model.ModularModel`), or fix it at ``eta`` (the thesis: 1).
        radius: fit a radius per module (eq. 2.2 with ``max(0, d - radius)``); off: radius 0.
        modules: module names, a subset of the features' names (default target, obstacle, path).
        eta: the fixed confidence when ``estimate_eta`` is False.
        eta_max: the largest eta (on the normalised-reward scale) when estimating it.
        reward_bounds: bounds of each reward (signed: the fit decides attraction or avoidance).
        discount_bounds: bounds of each discount; default [0.1, 0.9], the thesis's (its
            Figure 4.4 values 0.100 and 0.900 recur). Near 1 a module's Q is flat in distance and
            its reward unidentifiable (``r * gamma ** d ~ r + r d log gamma``: only the product
            ``r log gamma`` matters), near 0 it only acts on contact; with [0, 1] the
            likelihood has several optima (docs/table-4.2.md).
        radius_bounds: bounds of each radius in metres (with ``radius=True``).
        objects: ``"nearest"`` (the thesis) or ``"sum"`` over the module's instances in the
            features (with ``NavigationConfig.k_nearest`` > 1 or None).
    """
    names = tuple(modules)
    if not names:
        raise ValueError("navigation_model needs at least one module")
    built = tuple(
        Module(
            name,
            reward_bounds=tuple(reward_bounds),
            discount_bounds=tuple(discount_bounds),
            radius_bounds=tuple(radius_bounds) if radius else None,
            objects=objects,
        )
        for name in names
    )
    return ModularModel(built, estimate_eta=estimate_eta, eta=eta, eta_max=eta_max)


def without_module(model: ModularModel, name: str) -> ModularModel:
    """``model`` with module ``name`` removed (for module importance)."""
    if name not in model.module_names:
        raise ValueError(f"module {name!r} is not in the model {model.module_names}")
    if len(model.modules) == 1:
        raise ValueError(f"cannot remove {name!r}: it is the model's only module")
    kept = tuple(m for m in model.modules if m.name != name)
    return dataclasses.replace(model, modules=kept)


# ----- fitting -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FitSettings:
    """How a model is fitted: the settings that travel together from a study to the optimizer.

    Attributes:
        method: ``"cmaes"`` (the thesis's optimizer) or ``"lbfgs"`` (multi-start L-BFGS-B).
        l1: L1 weight lambda of eq. 2.7 on the (scaled) rewards.
        random_state: the optimizer's seed.
        likelihood: ``"honest"`` (default) or ``"thesis"``: maximise the likelihood of the
            normalised rewards at eta = 1 instead (:class:`pmirl.objective.Objective`); the
            result's ``log_likelihood`` is then that convention's.
        options: optimizer options, over :data:`DEFAULT_OPTIONS` (e.g. ``{"n_starts": 2}``).
        intervals: None, ``"profile"`` or ``"hessian"`` (:mod:`pmirl.fitting.intervals`):
            intervals of the fitted parameters in the result's ``intervals``.
        level: coverage of the intervals.
    """

    method: str = "cmaes"
    l1: float = 0.0
    random_state: int = 0
    likelihood: str = "honest"
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    intervals: str | None = None
    level: float = 0.95

    def __post_init__(self) -> None:
        if self.intervals is not None and self.intervals not in INTERVAL_METHODS:
            raise ValueError(
                f"unknown interval method {self.intervals!r}; choose one of {INTERVAL_METHODS}"
            )
        if not 0.0 < self.level < 1.0:
            raise ValueError(f"level must lie in (0, 1), got {self.level}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose one of {METHODS}")
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {self.likelihood!r}")
        if self.l1 < 0:
            raise ValueError(f"l1 must be >= 0, got {self.l1}")

    @property
    def optimizer_options(self) -> dict[str, Any]:
        """The optimizer's options: :data:`DEFAULT_OPTIONS` of the method, then ``options``."""
        return {**DEFAULT_OPTIONS[self.method], **self.options}

    def replace(self, **changes) -> FitSettings:
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready settings, with the optimizer options in full."""
        return {**dataclasses.asdict(self), "options": to_jsonable(self.optimizer_options)}


def check_optimizer(method: str, n_starts: int = 1, where: str = "") -> None:
    """Checks of an optimizer's settings: ``method`` one of :data:`pmirl.fitting.METHODS`,
    ``n_starts`` (L-BFGS starts) at least 1.

    Raises:
        ValueError: naming ``where`` (e.g. the settings' class), the setting and its value.
    """
    prefix = f"{where}: " if where else ""
    if method not in METHODS:
        raise ValueError(f"{prefix}method must be one of {METHODS}, got {method!r}")
    if n_starts < 1:
        raise ValueError(f"{prefix}n_starts must be >= 1, got {n_starts}")


@dataclasses.dataclass
class ScaledFit:
    """Settings of a scaled-reward fit (eta estimated, ``|eta * w_m| <= eta_max``).

    The base of the settings of per-trial fits (Figure 4.7) and likelihood surfaces (Figure
    4.6, :class:`pmirl.navigation.surface.SurfaceSettings`).

    Attributes:
        eta_max: bound of the scaled rewards (eta on the normalised scale up to this per module).
        discount_bounds: bounds of the discounts (default the thesis's [0.1, 0.9]).
        method: the optimizer (:data:`pmirl.fitting.METHODS`).
        n_starts: L-BFGS starts.
    """

    eta_max: float = 1000.0
    discount_bounds: tuple[float, float] = THESIS_DISCOUNT_BOUNDS
    method: str = "lbfgs"
    n_starts: int = 8

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_optimizer(self.method, self.n_starts, name)
        if not self.eta_max > 0:
            raise ValueError(f"{name}: eta_max must be positive, got {self.eta_max}")
        self.discount_bounds = tuple(float(b) for b in self.discount_bounds)
        if not 0.0 <= self.discount_bounds[0] < self.discount_bounds[1] <= 1.0:
            raise ValueError(f"{name}: bad discount_bounds {self.discount_bounds}")

    def model(self) -> ModularModel:
        """The navigation model: eta estimated, rewards and discounts within the bounds."""
        return navigation_model(
            estimate_eta=True, eta_max=self.eta_max, discount_bounds=self.discount_bounds
        )

    def fit_settings(self, seed: int) -> FitSettings:
        """The :class:`FitSettings` of a fit seeded by ``seed``."""
        options = {"n_starts": self.n_starts} if self.method == "lbfgs" else {}
        return FitSettings(self.method, random_state=seed, options=options)


def _demos(data: NavigationDecisions | Demonstrations) -> Demonstrations:
    demos = data.demos if isinstance(data, NavigationDecisions) else data
    if not isinstance(demos, Demonstrations):
        raise ValueError(
            f"expected NavigationDecisions or Demonstrations, got {type(data).__name__}"
        )
    return demos


@single_threaded_blas
def fit_decisions(
    data: NavigationDecisions | Demonstrations,
    model: ModularModel | None = None,
    settings: FitSettings | None = None,
    weights: np.ndarray | None = None,
) -> FitResult:
    """Fit ``model`` (default :func:`navigation_model`) to decisions by eq. 2.5 / 2.7.

    Args:
        data: the decisions.
        model: the model; default ``navigation_model()`` (eta estimated, no radius).
        settings: optimizer, L1 weight, seed, likelihood convention (default
            :class:`FitSettings`: CMA-ES, no L1, seed 0, honest likelihood).
        weights: ``[N]`` per-decision weights (0 leaves a decision out).
    """
    settings = settings or FitSettings()
    demos = _demos(data)
    model = model or navigation_model()
    return fit(
        model,
        demos,
        method=settings.method,
        l1=settings.l1,
        random_state=settings.random_state,
        intervals=settings.intervals,
        level=settings.level,
        objective=_objective(model, demos, settings, weights),
        **settings.optimizer_options,
    )


def _objective(model, demos: Demonstrations, settings: FitSettings, weights=None) -> Objective:
    return Objective(model, demos, weights=weights, l1=settings.l1, likelihood=settings.likelihood)


@single_threaded_blas
def fit_decisions_many(
    data: Sequence[NavigationDecisions | Demonstrations],
    model: ModularModel | None = None,
    settings: Sequence[FitSettings] = (),
) -> list[FitResult]:
    """:func:`fit_decisions` of each data set with its settings (those may differ only in
    their seed): with L-BFGS all at once (:func:`pmirl.fitting.fit_many`, the same fits but
    for the rounding of the batched evaluations), otherwise one after the other.

    Raises:
        ValueError: not one settings per data set, or settings that differ beyond the seed.
    """
    settings = list(settings)
    if len(settings) != len(data):
        raise ValueError(f"{len(data)} data sets and {len(settings)} settings")
    if not settings:
        return []
    first = settings[0]
    if any(s.replace(random_state=first.random_state) != first for s in settings):
        raise ValueError("fit_decisions_many: the settings may differ only in random_state")
    model = model or navigation_model()
    if first.method != "lbfgs" or first.intervals is not None:
        return [fit_decisions(d, model, s) for d, s in zip(data, settings, strict=True)]
    demos = [_demos(d) for d in data]
    return fit_many(
        model,
        demos,
        method=first.method,
        l1=first.l1,
        random_state=[s.random_state for s in settings],
        objectives=[_objective(model, d, first) for d in demos],
        **first.optimizer_options,
    )


def q_values(model: ModularModel, theta: np.ndarray, data) -> np.ndarray:
    """Global Q ``[N, A]`` (thesis eq. 2.1, 2.2) of ``theta`` on decisions or features."""
    features = data if isinstance(data, Features) else _demos(data).features
    return model.q_values(theta, features)


def policy_eta(model: ModularModel, theta: np.ndarray) -> float:
    """The eta multiplying :func:`q_values` in the policy (1 with ``estimate_eta``, where it is
    folded into the scaled rewards)."""
    return float(model.unpack(model.check_theta(theta))[3])


def normalized_q(model: ModularModel, theta: np.ndarray, data) -> np.ndarray:
    """Q ``[N, A]`` of the normalised rewards (``sum |r| = 1``) with the fitted discounts.

    Q is linear in the rewards (eq. 2.1, 2.2), so this is ``Q(theta) / sum |r(theta)|``.
    """
    scale = float(np.abs(np.asarray(model.unpack(model.check_theta(theta))[0])).sum())
    q = q_values(model, theta, data)
    return q / scale if scale > 0 else np.zeros_like(q)


def thesis_log_likelihood(model: ModularModel, theta: np.ndarray, data) -> float:
    """The thesis's likelihood convention: the normalised rewards with eta = 1 (eq. 2.5).

    The thesis reports normalised rewards (Figure 4.4) and its Table 4.2 log likelihoods are all
    close to the random agent's ``N log(1/A)``: they appear to be the likelihood of the
    *normalised* rewards at eta = 1. The honest likelihood (the fitted eta) is
    :attr:`FitResult.log_likelihood`.
    """
    demos = _demos(data)
    return float(
        per_decision_log_likelihood(normalized_q(model, theta, demos), demos.actions, 1.0).sum()
    )


def fit_summary(result: FitResult, data=None) -> dict:
    """Every number of a fit, JSON-ready, plus the thesis-convention log likelihood on ``data``
    (the decisions it was fitted to)."""
    out = result.to_dict()
    if data is not None:
        out["thesis_log_likelihood"] = thesis_log_likelihood(result.model, result.params, data)
    return to_jsonable(out)


# ----- studies -------------------------------------------------------------------------------


def tasks_of(trials: Sequence[Trial], task: int | Iterable[int] | None = None) -> list[int]:
    """The tasks to process: ``task`` (one or several, checked against the trials) or every
    task present, sorted."""
    present = sorted({t.task for t in trials})
    if task is None:
        return present
    wanted = [int(task)] if isinstance(task, int | np.integer) else sorted(int(t) for t in task)
    missing = [t for t in wanted if t not in present]
    if missing:
        raise ValueError(f"no trials of task(s) {missing}; the trials have tasks {present}")
    return wanted


def group_trials(
    trials: Sequence[Trial], by: str = "pooled", task: int | Iterable[int] | None = None
) -> list[tuple[dict, list[Trial]]]:
    """The trials of each fit: ``(key, trials)`` per task and (subject / trial).

    ``key`` has ``task`` and, for ``by="subject"``, ``subject``; for ``by="trial"`` also
    ``trial``. A trial is identified by ``(subject, trial)``: trial numbers repeat between
    subjects.
    """
    if by not in GROUPINGS:
        raise ValueError(f"by must be one of {GROUPINGS}, got {by!r}")
    if not trials:
        raise ValueError("no trials to fit")
    out = []
    for number in tasks_of(trials, task):
        of_task = [t for t in trials if t.task == number]
        if by == "pooled":
            out.append(({"task": number}, of_task))
        elif by == "subject":
            for subject in sorted({t.subject for t in of_task}, key=subject_key):
                out.append(
                    (
                        {"task": number, "subject": subject},
                        [t for t in of_task if t.subject == subject],
                    )
                )
        else:
            for t in sorted(of_task, key=lambda t: (subject_key(t.subject), t.trial)):
                out.append(({"task": number, "subject": t.subject, "trial": t.trial}, [t]))
    return out


def _config_dict(config: NavigationConfig) -> dict:
    return to_jsonable(dataclasses.asdict(config))


def model_dict(model: ModularModel) -> dict:
    """The model's settings, JSON-ready."""
    return to_jsonable(
        {
            "modules": [dataclasses.asdict(m) for m in model.modules],
            "estimate_eta": model.estimate_eta,
            "eta": model.eta,
            "eta_max": model.eta_max,
        }
    )


def attach_derived_intervals(
    result: FitResult, demos: Demonstrations, settings: FitSettings
) -> None:
    """Delta-method intervals of the normalised rewards and eta (Wald intervals only).

    With ``settings.intervals == "hessian"``, a model with eta estimated and every reward free
    gets ``<module>.normalized_reward`` and ``eta`` intervals
    (:func:`pmirl.fitting.intervals.fit_intervals`) next to those of the fitted parameters.
    """
    from pmirl.fitting.intervals import fit_intervals

    model = result.model
    if settings.intervals != "hessian" or not model.estimate_eta:
        return
    if any(m.fixed_reward is not None for m in model.modules):
        return
    objective = Objective(model, demos, l1=settings.l1, likelihood=settings.likelihood)
    derived = fit_intervals(result, demos, settings.level, objective=objective)
    for name in model.module_names:
        weight = derived[f"{name}.weight"]
        result.intervals[f"{name}.normalized_reward"] = (weight["low"], weight["high"])
    result.intervals["eta"] = (derived["eta"]["low"], derived["eta"]["high"])
    result.interval_method += "; delta method for the normalised rewards and eta"


@dataclasses.dataclass(frozen=True)
class GroupResult:
    """The fit of one group of trials (:func:`fit_groups`).

    Attributes:
        key: ``task`` and, by grouping, ``subject`` and ``trial``.
        n_trials: trials in the group.
        result: the fit.
        report: the group's decision counts (:func:`pmirl.navigation.decisions.decisions`).
        thesis_log_likelihood: :func:`thesis_log_likelihood` on the group's decisions.
    """

    key: dict
    n_trials: int
    result: FitResult
    report: dict
    thesis_log_likelihood: float

    def summary(self) -> dict:
        """:func:`fit_summary` of the fit on its decisions, JSON-ready."""
        return {**fit_summary(self.result), "thesis_log_likelihood": self.thesis_log_likelihood}


@dataclasses.dataclass(frozen=True)
class GroupFits:
    """Every group's fit and the settings they were made with (:func:`fit_groups`)."""

    by: str
    groups: tuple[GroupResult, ...]
    config: NavigationConfig
    model: ModularModel
    settings: FitSettings
    wall_time: float


def _fit_group(unit: tuple, seed: int) -> tuple:
    """One group's fit: a work unit of :func:`fit_groups` (its seed is the settings'
    ``random_state``, the same for every group, not ``seed``)."""
    group, config, model, settings, derived = unit
    data, report = decisions(group, config)
    result = fit_decisions(data, model, settings)
    if derived:
        attach_derived_intervals(result, data.demos, settings)
    thesis = thesis_log_likelihood(result.model, result.params, data)
    return result, to_jsonable(report["total"]), thesis


def fit_groups(
    trials: Sequence[Trial],
    by: str = "pooled",
    task: int | Iterable[int] | None = None,
    config: NavigationConfig | None = None,
    model: ModularModel | None = None,
    settings: FitSettings | None = None,
    progress: bool = False,
    *,
    derived: bool = False,
    advance: Callable[..., None] | None = None,
) -> GroupFits:
    """Fit the navigation model to each group of trials: per task, pooled over subjects, per
    subject or per trial. Each group is a work unit (:func:`pmirl.parallel.map_units`): in this
    process, or on the cluster of an enclosing :func:`pmirl.parallel.cluster` block, with the
    same results.

    Args:
        trials: walking trials (:func:`pmirl.data.io.read_trials`,
            :func:`pmirl.data.frames.trials_from_frames`).
        by: ``"pooled"``, ``"subject"`` or ``"trial"`` (:func:`group_trials`).
        task: one task, several, or None for every task in ``trials``.
        config: how trajectories become decisions (default :class:`NavigationConfig`).
        model: the model; default :func:`navigation_model` (eta estimated, no radius).
        settings: how each group is fitted (:class:`FitSettings`; the same seed for every fit).
            ``intervals="hessian"`` gives Wald intervals of the fitted parameters,
            ``"profile"`` profile-likelihood intervals (slower).
        progress: show a progress bar (stderr).
        derived: with Wald intervals, also those of the normalised rewards and eta
            (:func:`attach_derived_intervals`).
        advance: an outer progress callback, called once per group (instead of a bar).

    Raises:
        ValueError: an unknown grouping, no trials, or a task without trials.
    """
    from pmirl.parallel import map_units
    from pmirl.report import progress as progress_bar

    config = config or NavigationConfig()
    model = model or navigation_model()
    settings = settings or FitSettings()
    groups = group_trials(trials, by, task)
    units = {i: (group, config, model, settings, derived) for i, (_, group) in enumerate(groups)}
    start = time.perf_counter()
    with progress_bar(len(groups), f"fitting ({by})", enabled=progress and not advance) as bar:
        done = map_units(_fit_group, units, advance=advance or bar)
    results = tuple(GroupResult(key, len(group), *done[i]) for i, (key, group) in enumerate(groups))
    return GroupFits(by, results, config, model, settings, time.perf_counter() - start)


def fit_study(trials: Sequence[Trial], by: str = "pooled", **options: Any) -> dict:
    """Fit the navigation model per task: pooled over subjects (the thesis), per subject or per
    trial, as a JSON-ready dict (:func:`fit_groups`; :func:`pmirl.navigation.study.fit_subjects`
    gives the same fits as an object).

    Args:
        trials: walking trials (e.g. from :func:`pmirl.data.io.read_trials`).
        by: ``"pooled"`` (the thesis), ``"subject"`` or ``"trial"``.
        options: those of :func:`fit_groups` (``task``, ``config``, ``model``, ``settings``,
            ``progress``).

    Returns:
        A JSON-ready dict: ``settings``, ``fits`` (one per group: the key, ``n_trials``,
        ``n_decisions``, ``normalized_rewards``, ``discounts``, ``radii``, ``eta``,
        ``log_likelihood`` (honest), ``thesis_log_likelihood``, optimizer details), the
        ``decisions_report`` counts per group, ``wall_time_s`` and ``table`` (plain text).
    """
    study = fit_groups(trials, by, **options)
    fits = [
        {
            **g.key,
            "n_trials": g.n_trials,
            **g.summary(),
            "excluded": g.report["excluded"],
            "flagged": g.report["flagged"],
        }
        for g in study.groups
    ]
    out = {
        "settings": {
            "by": by,
            **study.settings.to_dict(),
            "model": model_dict(study.model),
            "navigation": _config_dict(study.config),
        },
        "fits": fits,
        "wall_time_s": study.wall_time,
    }
    out["table"] = fit_table(out)
    return to_jsonable(out)


def parameter_columns(modules: Sequence[str]) -> list[str]:
    """The table columns of a fit's normalised rewards and discounts: ``r m`` then ``γ m``."""
    return [f"r {m}" for m in modules] + [f"γ {m}" for m in modules]


def parameter_cells(fit: dict, modules: Sequence[str], digits: int = 3) -> list[str]:
    """The cells of :func:`parameter_columns` from a fit summary (:func:`fit_summary`; a
    module it lacks is n/a)."""
    rewards, discounts = fit["normalized_rewards"], fit["discounts"]
    return [fmt(rewards.get(m), digits) for m in modules] + [
        fmt(discounts.get(m), digits) for m in modules
    ]


def fit_table(study: dict) -> str:
    """A plain-text (Markdown) table of a :func:`fit_study` result."""
    from pmirl.report import markdown_table

    fits = study["fits"]
    if not fits:
        return "(no fits)"
    modules = fits[0]["modules"]
    key_cols = [k for k in ("task", "subject", "trial") if k in fits[0]]
    with_radius = any(m.get("radius_bounds") for m in study["settings"]["model"]["modules"])
    header = key_cols + ["N"] + parameter_columns(modules)
    if with_radius:
        header += [f"radius {m}" for m in modules]
    header += ["eta", "LL", "LL thesis (eta=1)"]
    rows = []
    for f in fits:
        row = [str(f[k]) for k in key_cols] + [str(f["n_decisions"])]
        row += parameter_cells(f, modules)
        if with_radius:
            row += [fmt(f["radii"][m], 3) for m in modules]
        row += [
            fmt(f["eta"], 2),
            fmt(f["log_likelihood"], 1),
            fmt(f.get("thesis_log_likelihood"), 1),
        ]
        rows.append(row)
    return markdown_table(rows, header)


# ----- one pooled fit per task (thesis Figure 4.4) ------------------------------------------


@dataclasses.dataclass
class TaskFit:
    """The pooled fit of one task: the model, its ``theta`` and the fit's summary.

    Attributes:
        task: the task.
        model: the fitted model (:func:`pmirl.navigation.fit.navigation_model`).
        theta: the fitted parameter vector.
        summary: :func:`pmirl.navigation.fit.fit_summary` of the fit (normalised rewards,
            discounts, eta, log likelihoods, optimizer details), JSON-ready.
    """

    task: int
    model: ModularModel
    theta: np.ndarray
    summary: dict

    @classmethod
    def from_summary(cls, task: int, summary: dict, model: ModularModel | None = None) -> TaskFit:
        """A TaskFit from a fit summary (e.g. the ``"fit"`` entry of
        :func:`pmirl.navigation.evaluate.evaluate_decisions`): ``theta`` is read from its
        ``parameters``."""
        model = model or navigation_model()
        params = summary["parameters"]
        missing = [n for n in model.parameter_names if n not in params]
        if missing:
            raise ValueError(f"task {task}: the fit summary has no parameter(s) {missing}")
        theta = np.array([params[n] for n in model.parameter_names], dtype=np.float64)
        return cls(int(task), model, model.check_theta(theta), summary)

    def vector(self, key: str) -> list[float]:
        """``normalized_rewards`` or ``discounts`` in :data:`MODULE_NAMES` order."""
        values = self.summary[key]
        return [float(values[m]) for m in MODULE_NAMES]

    @property
    def eta(self) -> float:
        return float(self.summary["eta"])

    def agent(self) -> ModularAgent:
        """The modular agent with these parameters (scored on decisions, walked by
        :func:`pmirl.navigation.simulate.walk`)."""
        return ModularAgent(self.model, self.theta)

    def to_dict(self) -> dict:
        """The task, the normalised rewards, discounts and eta, and the fit's summary."""
        return to_jsonable(
            {
                "task": self.task,
                "normalized_rewards": self.vector("normalized_rewards"),
                "discounts": self.vector("discounts"),
                "eta": self.eta,
                "modules": list(MODULE_NAMES),
                "fit": self.summary,
            }
        )


def fit_tasks(
    trials: Sequence[Trial],
    tasks: Sequence[int],
    navigation: NavigationConfig | None = None,
    settings: FitSettings | None = None,
    advance: Callable[..., None] | None = None,
) -> dict[int, TaskFit]:
    """The pooled fit of each task (all subjects' decisions together, thesis Figure 4.4).

    Args:
        trials: the trials.
        tasks: the tasks to fit (each a work unit of :func:`fit_groups`).
        navigation: the decisions' settings (default :class:`NavigationConfig`).
        settings: how each task is fitted (:class:`FitSettings`; the same seed for every task).
        advance: progress callback, called once per task.
    """
    study = fit_groups(trials, "pooled", tasks, navigation, settings=settings, advance=advance)
    return {
        int(g.key["task"]): TaskFit(int(g.key["task"]), study.model, g.result.params, g.summary())
        for g in study.groups
    }
