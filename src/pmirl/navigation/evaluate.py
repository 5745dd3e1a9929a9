"""Evaluating agents on human walking decisions (thesis section 4.2, Table 4.2).

Metrics, per agent, on a set of decisions:

- **angular difference** (degrees): the mean angle between the human's action and the action
  the agent chooses in the same state (the argmax of its preferences; the random agent draws
  uniformly, seeded). ``angular_difference_deg`` compares with the human's action as mapped to
  the action set (the thesis); ``angular_difference_observed_deg`` with the human's observed,
  undiscretised turn; ``expected_angular_difference_deg`` is the expectation under the agent's
  stochastic policy instead of its choice.
- **log likelihood** of the human's actions under the agent's stochastic policy (thesis
  eq. 2.5), in two conventions:

  - ``log_likelihood`` (*honest*): the modular agent with its fitted eta (eta estimated with
    the normalised rewards); the Reflex agent with its maximum-likelihood temperature
    (:meth:`pmirl.navigation.agents.ReflexAgent.fit`, scores in steps);
  - ``thesis_log_likelihood`` (*thesis*): the modular agent's normalised rewards
    (``sum |r| = 1``) at eta = 1 (:func:`pmirl.navigation.fit.thesis_log_likelihood`); the
    Reflex agent's score (the change of distance to its object, in metres) at eta = 1
    (``thesis_log_likelihood_step``: the same in steps, a unit scale in [-1, 1]). Both are
    close to the random agent's ``-N log A``, as the thesis's are; at eta = 1 they compare the
    *scales* of the agents' preferences more than how well they predict.

Each metric is computed **in sample** (fit on every decision, score the same) and
**cross-validated** over trials: the trials (identified by subject *and* trial number) are split
into ``k`` folds, seeded; each fold's trials are scored by the agents fitted on the other folds'
trials, and the held-out scores are summed (log likelihood) or averaged over decisions
(angular difference). A trial is never in both a fit and its scoring.

**Module importance**: the cross-validated log likelihood lost when a module is removed from the
model and the model refitted on each fold: ``CV LL(full) - CV LL(without the module)``. Positive:
the module predicts held-out behaviour; about 0: it does not.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from pmirl.data.trial import Trial
from pmirl.fitting.pool import default_processes, thread_map, thread_safe
from pmirl.metrics import angular_difference_deg
from pmirl.model import ModularModel
from pmirl.navigation.agents import RandomAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig, NavigationDecisions, decisions
from pmirl.navigation.fit import (
    FitSettings,
    _config_dict,
    fit_decisions,
    fit_summary,
    model_dict,
    navigation_model,
    normalized_q,
    policy_eta,
    q_values,
    tasks_of,
    without_module,
)
from pmirl.parallel import map_units, no_progress
from pmirl.report import fmt, markdown_table, spawn_seeds, to_jsonable
from pmirl.report import progress as progress_bar
from pmirl.softmax import per_decision_log_likelihood, softmax_policy

AGENTS = ("modular", "reflex", "reflex_target", "random")
REFLEX_VARIANTS: dict[str, dict] = {
    "reflex": {},
    "reflex_target": {"obstacle": None, "path": None},
}
"""Reflex agents (:class:`pmirl.navigation.agents.ReflexAgent` arguments): ``reflex`` is the
thesis's description (the nearest target or the nearest obstacle, whichever is closer);
``reflex_target`` only chases the nearest target (it reproduces the thesis's Reflex angular
differences in tasks 2 to 4, see docs/table-4.2.md)."""
REFLEX_HONEST_UNITS = "step"
"""Units of the Reflex score for the honest likelihood (its eta is fitted, so units only
change the per-decision scaling)."""
REFLEX_THESIS_UNITS = "metre"
"""Units of the Reflex score under the thesis convention (eta = 1): the change of distance in
metres, as docs/navigation.md suggests; ``thesis_log_likelihood_step`` also reports the score in
steps (unit scale, in [-1, 1])."""


# ----- cross-validation splits -------------------------------------------------------------


def trial_keys(data: NavigationDecisions) -> np.ndarray:
    """``[N]`` the trial of each decision as ``"subject/trial"`` (trial numbers repeat between
    subjects, so the subject is part of a trial's identity)."""
    groups = data.groups
    missing = [k for k in ("subject", "trial") if k not in groups]
    if missing:
        raise ValueError(f"the decisions have no {missing} group(s): cannot split by trial")
    return np.array([f"{s}/{t}" for s, t in zip(groups["subject"], groups["trial"], strict=True)])


def trial_folds(data: NavigationDecisions, n_folds: int, seed: int = 0) -> np.ndarray:
    """``[N]`` fold index of each decision: whole trials assigned to ``n_folds`` folds.

    The trials are shuffled with ``np.random.default_rng(seed)`` and dealt round-robin, so the
    folds hold (nearly) equal numbers of trials.

    Raises:
        ValueError: fewer than 2 folds, or more folds than trials.
    """
    keys = trial_keys(data)
    unique = np.unique(keys)
    if n_folds < 2:
        raise ValueError(f"cross-validation needs at least 2 folds, got {n_folds}")
    if n_folds > unique.size:
        raise ValueError(
            f"{n_folds} folds but only {unique.size} trials: use at most {unique.size} folds"
        )
    order = np.random.default_rng(seed).permutation(unique.size)
    fold_of_trial = np.empty(unique.size, dtype=np.int64)
    fold_of_trial[order] = np.arange(unique.size) % n_folds
    return fold_of_trial[np.searchsorted(unique, keys)]


# ----- metrics -----------------------------------------------------------------------------


def decision_scores(
    q: np.ndarray,
    eta: float,
    data: NavigationDecisions,
    chosen: np.ndarray | None = None,
    thesis_q: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-decision metrics of an agent with preferences ``q [N, A]`` and confidence ``eta``.

    Args:
        q: the agent's preferences; its policy is ``softmax(eta * q)``.
        eta: the confidence of the honest likelihood.
        data: the human decisions.
        chosen: ``[N]`` the agent's chosen actions (default: argmax of ``q``, lowest on ties).
        thesis_q: preferences on the thesis's unit scale, scored at eta = 1 (default: ``q``).

    Returns:
        ``[N]`` arrays ``angular_difference_deg``, ``angular_difference_observed_deg``,
        ``expected_angular_difference_deg``, ``log_likelihood``, ``thesis_log_likelihood``.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (len(data), data.angles_deg.size):
        raise ValueError(f"q must have shape {(len(data), data.angles_deg.size)}, got {q.shape}")
    chosen = q.argmax(axis=1) if chosen is None else np.asarray(chosen, dtype=np.int64)
    angle = data.angles_deg[chosen]
    policy = softmax_policy(q, eta)
    per_action = angular_difference_deg(data.action_angle_deg[:, None], data.angles_deg[None, :])
    return {
        "angular_difference_deg": angular_difference_deg(data.action_angle_deg, angle),
        "angular_difference_observed_deg": angular_difference_deg(data.observed_turn_deg, angle),
        "expected_angular_difference_deg": (policy * per_action).sum(axis=1),
        "log_likelihood": per_decision_log_likelihood(q, data.actions, eta),
        "thesis_log_likelihood": per_decision_log_likelihood(
            q if thesis_q is None else thesis_q, data.actions, 1.0
        ),
    }


def summarize_scores(scores: dict[str, np.ndarray]) -> dict[str, float]:
    """Means of the angular differences and sums of the log likelihoods over decisions."""
    n = int(scores["log_likelihood"].size)
    out = {k: float(np.mean(v)) for k, v in scores.items() if "angular" in k}
    out["log_likelihood"] = float(np.sum(scores["log_likelihood"]))
    out["log_likelihood_per_decision"] = out["log_likelihood"] / max(n, 1)
    for key in ("thesis_log_likelihood", "thesis_log_likelihood_step"):
        if key in scores:
            out[key] = float(np.sum(scores[key]))
    out["n_decisions"] = n
    return out


def _concat(parts: list[dict[str, np.ndarray]], index: list[np.ndarray], n: int):
    out = {}
    for key in parts[0]:
        full = np.full(n, np.nan)
        for part, idx in zip(parts, index, strict=True):
            full[idx] = part[key]
        out[key] = full
    return out


# ----- the agents --------------------------------------------------------------------------


def _modular_scores(model: ModularModel, theta: np.ndarray, data: NavigationDecisions):
    q = q_values(model, theta, data)
    return decision_scores(
        q, policy_eta(model, theta), data, thesis_q=normalized_q(model, theta, data)
    )


def _reflex(train: NavigationDecisions, variant: dict) -> ReflexAgent:
    return ReflexAgent(units=REFLEX_HONEST_UNITS, **variant).fit(train)


def _reflex_scores(agent: ReflexAgent, data: NavigationDecisions, variant: dict):
    q = agent.q_values(data)
    thesis_q = ReflexAgent(units=REFLEX_THESIS_UNITS, eta=1.0, **variant).q_values(data)
    scores = decision_scores(q, agent.eta_used, data, thesis_q=thesis_q)
    step_q = ReflexAgent(units="step", eta=1.0, **variant).q_values(data)
    scores["thesis_log_likelihood_step"] = per_decision_log_likelihood(step_q, data.actions, 1.0)
    return scores


def _random_scores(data: NavigationDecisions, random_state: int):
    agent = RandomAgent()
    q = agent.q_values(data)
    return decision_scores(q, 1.0, data, chosen=agent.choose(data, random_state=random_state))


# ----- settings ----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class EvalSettings:
    """How agents are evaluated: folds, seeds and the fits (thesis Table 4.2).

    Attributes:
        folds: folds of the cross-validation over trials (< 2: in-sample only).
        seed: seed of the fold split, of the fits (spawned per fit) and of the random agent.
        method: optimizer of the in-sample fit (``"cmaes"``, the thesis, or ``"lbfgs"``).
        cv_method: optimizer of the per-fold fits (default multi-start L-BFGS).
        l1: L1 weight of eq. 2.7.
        likelihood: the likelihood the modular fits maximise: ``"honest"`` (default) or
            ``"thesis"`` (normalised rewards at eta = 1; then only ``thesis_log_likelihood``
            of the modular agent is meaningful, see :class:`pmirl.navigation.fit.FitSettings`).
        importance: also compute module importance (one refit per module and fold).
        check_optimizer: also fit in sample with the other optimizer and report the difference.
        options / cv_options: optimizer options of the in-sample / per-fold fits.
    """

    folds: int = 5
    seed: int = 0
    method: str = "cmaes"
    cv_method: str = "lbfgs"
    l1: float = 0.0
    likelihood: str = "honest"
    importance: bool = True
    check_optimizer: bool = False
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    cv_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.fit_settings(0)
        self.fit_settings(0, cv=True)

    @property
    def cross_validated(self) -> bool:
        """Whether there is a cross-validation (at least 2 folds)."""
        return self.folds >= 2

    def fit_settings(self, random_state: int, cv: bool = False) -> FitSettings:
        """The :class:`FitSettings` of the in-sample fit (or of a fold's, ``cv=True``)."""
        return FitSettings(
            method=self.cv_method if cv else self.method,
            l1=self.l1,
            random_state=int(random_state),
            likelihood=self.likelihood,
            options=dict(self.cv_options if cv else self.options),
        )

    def replace(self, **changes) -> EvalSettings:
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def n_fits(self, n_tasks: int, n_modules: int) -> int:
        """Number of model fits of an evaluation of ``n_tasks`` tasks (for a progress bar)."""
        per_fold = 1 + (n_modules if self.importance else 0)
        cv = self.folds * per_fold if self.cross_validated else 0
        return n_tasks * (1 + int(self.check_optimizer) + cv)

    def to_dict(self) -> dict:
        """JSON-ready settings (the keys of ``evaluate_study(...)["settings"]``)."""
        return {
            "n_folds": self.folds,
            "seed": self.seed,
            "method": self.method,
            "cv_method": self.cv_method,
            "l1": self.l1,
            "likelihood": self.likelihood,
            "importance": self.importance,
            "check_optimizer": self.check_optimizer,
            "options": self.fit_settings(0).optimizer_options,
            "cv_options": self.fit_settings(0, cv=True).optimizer_options,
        }


# ----- one task ----------------------------------------------------------------------------


def _in_sample(data, model, settings: EvalSettings, seeds, advance) -> tuple[dict, dict]:
    """The in-sample fit and scores of every agent (and the optimizer check)."""
    result = fit_decisions(data, model, settings.fit_settings(seeds[0]))
    advance()
    out: dict = {"fit": fit_summary(result, data), "reflex_eta": {}}
    agents = {
        "modular": {"in_sample": summarize_scores(_modular_scores(model, result.params, data))}
    }
    for name, variant in REFLEX_VARIANTS.items():
        reflex = _reflex(data, variant)
        agents[name] = {"in_sample": summarize_scores(_reflex_scores(reflex, data, variant))}
        out["reflex_eta"][name] = {"in_sample": reflex.eta_used, "folds": []}
    agents["random"] = {"in_sample": summarize_scores(_random_scores(data, seeds[1]))}
    if settings.check_optimizer:
        out["optimizer_check"] = _optimizer_check(data, model, settings, seeds[0], result)
        advance()
    return out, agents


def _optimizer_check(data, model, settings: EvalSettings, seed: int, result) -> dict:
    other = "lbfgs" if settings.method == "cmaes" else "cmaes"
    check = fit_decisions(
        data, model, settings.fit_settings(seed).replace(method=other, options={})
    )
    return {
        "method": settings.method,
        "other": other,
        "log_likelihood": result.log_likelihood,
        "other_log_likelihood": check.log_likelihood,
        "difference": check.log_likelihood - result.log_likelihood,
        "max_abs_parameter_difference": float(np.max(np.abs(check.params - result.params))),
        "other_fit": fit_summary(check, data),
    }


_FOLD_FIT_KEYS = ("normalized_rewards", "discounts", "radii", "eta", "log_likelihood", "converged")


def _fold_fits(data, folds, variants, settings: EvalSettings, seeds, advance) -> dict:
    """Every variant's fit on every fold's training trials: ``{(fold, variant): FitResult}``.

    The fits are independent (fold ``f`` is seeded ``seeds[3 + f]``), so they run on the cores
    (:func:`pmirl.fitting.pool.thread_map`, L-BFGS only); the results do not depend on it.
    """
    pairs = [(f, name) for f in range(settings.folds) for name in variants]

    def one(pair):
        f, name = pair
        fit_settings = settings.fit_settings(seeds[3 + f], cv=True)
        return fit_decisions(data, variants[name], fit_settings, weights=(folds != f) * 1.0)

    return dict(zip(pairs, thread_map(one, pairs, _threads(settings), done=advance), strict=True))


def _threads(settings: EvalSettings) -> int | None:
    """Threads for independent fits of these settings: the cores (None), or 1 where a fit
    may not share the process with another (CMA-ES with restarts, :mod:`pmirl.fitting.pool`)."""
    fits = (settings.fit_settings(0), settings.fit_settings(0, cv=True))
    safe = all(thread_safe(f.method, f.optimizer_options.get("restarts", 0)) for f in fits)
    return None if safe else 1


def _fold(data, f: int, folds, variants, fitted: dict):
    """Score fold ``f`` by every model variant fitted on the other folds' trials."""
    train = folds != f
    test_index = np.flatnonzero(~train)
    test = data.subset(test_index)
    keys = trial_keys(data)
    info = {
        "fold": f,
        "test_trials": sorted(set(keys[test_index].tolist())),
        "n_train": int(train.sum()),
        "n_test": int(test_index.size),
        "fits": {},
    }
    scores_of = {}
    for name, variant in variants.items():
        result = fitted[f, name]
        scores_of[name] = _modular_scores(variant, result.params, test)
        summary = result.to_dict()
        info["fits"][name] = {k: summary[k] for k in _FOLD_FIT_KEYS}
        info["fits"][name]["test_log_likelihood"] = float(scores_of[name]["log_likelihood"].sum())
    return info, scores_of, test, data.subset(np.flatnonzero(train))


def _cross_validate(data, model, settings: EvalSettings, seeds, advance, out, agents) -> None:
    """Cross-validated scores of every agent (and module importance), into ``out``/``agents``."""
    folds = trial_folds(data, settings.folds, settings.seed)
    tests = [np.flatnonzero(folds == f) for f in range(settings.folds)]
    variants = {"full": model}
    if settings.importance:
        variants.update({f"without {m}": without_module(model, m) for m in model.module_names})
    fitted = _fold_fits(data, folds, variants, settings, seeds, advance)
    parts: dict[str, list] = {name: [] for name in agents}
    variant_ll = {name: 0.0 for name in variants}
    fold_info = []
    for f in range(settings.folds):
        info, scores_of, test, train_data = _fold(data, f, folds, variants, fitted)
        for name, scores in scores_of.items():
            variant_ll[name] += float(scores["log_likelihood"].sum())
        parts["modular"].append(scores_of["full"])
        for name, variant in REFLEX_VARIANTS.items():
            reflex_f = _reflex(train_data, variant)
            out["reflex_eta"][name]["folds"].append(reflex_f.eta_used)
            parts[name].append(_reflex_scores(reflex_f, test, variant))
        parts["random"].append(_random_scores(test, seeds[2] + f))
        fold_info.append(info)
    for agent, agent_parts in parts.items():
        agents[agent]["cv"] = summarize_scores(_concat(agent_parts, tests, len(data)))
    out["cv"] = {
        "n_folds": settings.folds,
        "seed": settings.seed,
        "method": settings.cv_method,
        "folds": fold_info,
    }
    if settings.importance:
        out["importance"] = _importance(variant_ll, model.module_names, len(data))


def _importance(variant_ll: dict[str, float], modules: Sequence[str], n: int) -> dict:
    full = variant_ll["full"]
    return {
        m: {
            "cv_log_likelihood_full": full,
            "cv_log_likelihood_without": variant_ll[f"without {m}"],
            "loss": full - variant_ll[f"without {m}"],
            "loss_per_decision": (full - variant_ll[f"without {m}"]) / n,
        }
        for m in modules
    }


def evaluate_decisions(
    data: NavigationDecisions,
    model: ModularModel | None = None,
    settings: EvalSettings | None = None,
    advance: Callable[..., None] | None = None,
) -> dict:
    """Table 4.2 metrics of the modular, Reflex and random agents on one set of decisions.

    Args:
        data: the human decisions (one task, any number of subjects).
        model: the modular model (default :func:`pmirl.navigation.fit.navigation_model`).
        settings: folds, seeds, optimizers, importance (default :class:`EvalSettings`).
        advance: progress callback, called once per fit.

    Returns:
        A JSON-ready dict: ``n_decisions``, ``n_trials``, ``fit`` (the in-sample fit,
        :func:`pmirl.navigation.fit.fit_summary`), ``agents`` (agent -> ``in_sample`` /
        ``cv`` metrics, :func:`summarize_scores`), ``reflex_eta`` (per Reflex variant, in
        sample and per fold), ``cv`` (folds and per-fold fits), ``importance`` (module -> CV
        log likelihoods and loss) and ``optimizer_check``.
    """
    model = model or navigation_model()
    settings = settings or EvalSettings()
    advance = advance or no_progress
    seeds = spawn_seeds(settings.seed, 3 + max(settings.folds, 0))
    out: dict = {"n_decisions": len(data), "n_trials": int(np.unique(trial_keys(data)).size)}
    in_sample, agents = _in_sample(data, model, settings, seeds, advance)
    out.update(in_sample)
    if settings.cross_validated:
        _cross_validate(data, model, settings, seeds, advance, out, agents)
    out["agents"] = agents
    return to_jsonable(out)


def n_fits(n_tasks: int, n_modules: int, settings: EvalSettings | None = None) -> int:
    """Number of model fits :func:`evaluate_study` makes (for a progress bar)."""
    return (settings or EvalSettings()).n_fits(n_tasks, n_modules)


# ----- a study -----------------------------------------------------------------------------


PROCESS_MIN_SAMPLES = 5_000
"""Studies with fewer samples than this evaluate their tasks in one process by default: a
started process costs ~2 s (importing pmirl and JAX), about what a task of 1,000 decisions
takes (:func:`evaluate_study`)."""


def evaluate_study(
    trials: Sequence[Trial],
    task: int | Iterable[int] | None = None,
    config: NavigationConfig | None = None,
    model: ModularModel | None = None,
    settings: EvalSettings | None = None,
    progress: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    processes: int | None = None,
) -> dict:
    """Evaluate the modular, Reflex and random agents per task, pooled over subjects.

    Args:
        trials: walking trials (e.g. from :func:`pmirl.data.io.read_trials`).
        task: one task, several, or None for every task in ``trials``.
        config: how trajectories become decisions (default :class:`NavigationConfig`).
        model: the modular model; default :func:`pmirl.navigation.fit.navigation_model`.
        settings: folds, seeds, optimizers, importance (default :class:`EvalSettings`).
        progress: show a progress bar (stderr), by fit (on a cluster: a task's fits when the
            task finishes).
        scheduler, workers: run the tasks as Dask work units (:func:`pmirl.parallel.map_units`)
            on the scheduler at this address, or on a local cluster of ``workers`` processes;
            neither: the cluster of an enclosing :func:`pmirl.parallel.cluster` block, else
            in threads of this process (one after another where a fit may not share it,
            :func:`pmirl.fitting.pool.thread_safe`). The results are the same either way.
        processes: in this process's place, the tasks run in this many processes
            (:func:`pmirl.parallel.map_units`; their costs: their samples); None:
            ``PMIRL_PROCESSES``, else the cores for a study of at least
            :data:`PROCESS_MIN_SAMPLES` samples, else 1
            (:func:`pmirl.fitting.pool.default_processes`). Each process runs its tasks one
            after another where a fit may not share a process (CMA-ES with restarts reseeds
            NumPy's global generator, a process's own). The results are the same.

    Returns:
        A JSON-ready dict: ``settings``, ``tasks`` (task -> :func:`evaluate_decisions` result
        plus the ``decisions_report``), ``wall_time_s`` and ``table`` (plain text).
    """
    config = config or NavigationConfig()
    model = model or navigation_model()
    settings = settings or EvalSettings()
    tasks = tasks_of(trials, task)
    start = time.perf_counter()
    units = {t: ([tr for tr in trials if tr.task == t], config, model, settings) for t in tasks}
    steps = dict.fromkeys(units, settings.n_fits(1, len(model.modules)))
    costs = {t: sum(tr.n_samples for tr in unit[0]) for t, unit in units.items()}
    if processes is None:  # each process runs its share on _threads (1 for unsafe fits)
        processes = default_processes(len(units), sum(costs.values()) >= PROCESS_MIN_SAMPLES)
    with progress_bar(sum(steps.values()), "evaluating", enabled=progress) as advance:
        done = map_units(
            _evaluate_task,
            units,
            scheduler=scheduler,
            workers=workers,
            advance=advance,
            steps=steps,
            threads=_threads(settings),
            processes=processes,
            costs=costs,
        )
    results = {str(t): result for t, result in done.items()}
    out = {
        "settings": {
            **settings.to_dict(),
            "model": model_dict(model),
            "navigation": _config_dict(config),
            "reflex": _REFLEX_SETTINGS,
        },
        "tasks": results,
        "wall_time_s": time.perf_counter() - start,
    }
    out["table"] = evaluation_table(out)
    return to_jsonable(out)


def _evaluate_task(unit: tuple, seed: int, advance=no_progress) -> dict:
    """One task's evaluation (a work unit; its seeds come from its settings, not ``seed``)."""
    trials, config, model, settings = unit
    data, report = decisions(trials, config)
    result = evaluate_decisions(data, model, settings, advance=advance)
    result["decisions_report"] = report["total"]
    return result


_REFLEX_SETTINGS = {
    "variants": REFLEX_VARIANTS,
    "honest": f"ReflexAgent(units={REFLEX_HONEST_UNITS!r}) with its maximum-likelihood"
    " eta (fitted on the training trials of each fold)",
    "thesis": f"ReflexAgent(units={REFLEX_THESIS_UNITS!r}, eta=1)",
}


def evaluation_table(study: dict) -> str:
    """A plain-text (Markdown) table of an :func:`evaluate_study` result: per task and agent,
    angular difference and both log likelihoods, in sample and cross-validated."""
    header = [
        "task",
        "agent",
        "N",
        "ang. diff.",
        "LL",
        "LL thesis (eta=1)",
        "CV ang. diff.",
        "CV LL",
        "CV LL thesis",
    ]
    rows = []
    for task, result in study["tasks"].items():
        for agent in result["agents"]:
            ins = result["agents"][agent]["in_sample"]
            cv = result["agents"][agent].get("cv", {})
            rows.append(
                [
                    task,
                    agent,
                    str(ins["n_decisions"]),
                    fmt(ins["angular_difference_deg"], 2),
                    fmt(ins["log_likelihood"], 1),
                    fmt(ins["thesis_log_likelihood"], 1),
                    fmt(cv.get("angular_difference_deg"), 2),
                    fmt(cv.get("log_likelihood"), 1),
                    fmt(cv.get("thesis_log_likelihood"), 1),
                ]
            )
    return markdown_table(rows, header)


def importance_table(study: dict) -> str:
    """Module importance per task (cross-validated LL lost when the module is removed)."""
    tasks = [t for t, r in study["tasks"].items() if "importance" in r]
    if not tasks:
        return "(module importance not computed)"
    modules = list(study["tasks"][tasks[0]]["importance"])
    header = ["task"] + [f"{m}: CV LL loss" for m in modules] + ["CV LL (full)"]
    rows = []
    for t in tasks:
        imp = study["tasks"][t]["importance"]
        rows.append(
            [t]
            + [fmt(imp[m]["loss"], 1) for m in modules]
            + [fmt(imp[modules[0]]["cv_log_likelihood_full"], 1)]
        )
    return markdown_table(rows, header)
