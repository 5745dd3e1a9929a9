"""Thesis Table 4.1: recover two modules' rewards and discounts from a greedy gridworld expert.

Section 4.1.1: a 20x20 grid, 2 modules with 5 objects each, the agent sees the nearest object of
each module; the modular Q (eq. 2.1, 2.2) of known parameters gives the expert's policy on *all*
states, and modular IRL recovers ``(r1, r2, gamma1, gamma2)``. Three tasks (the thesis's truth):
``(1, 1, 0.9, 0.9)``, ``(1, 1, 0.9, 0.1)``, ``(1, -1, 0.9, 0.9)``.

For every task and every seeded random layout this builds the greedy expert and fits with CMA-ES
(or L-BFGS) in two settings side by side:

- ``eta-estimated``: eta fitted jointly (:class:`pmirl.model.ModularModel` with
  ``estimate_eta=True``: scaled rewards ``u = eta * r`` bounded by ``eta_max``); the rewards are
  only identified up to scale, so they are reported scaled so that ``max_m |r_m| = 1``.
- ``eta-fixed``: the thesis's setting, eta = 1 and rewards bounded in [-1, 1].

Reported per task and setting: truth, the thesis's recovered values, our mean, std and min-max
over the layouts, the profile-likelihood interval of every parameter (for the first
``interval_layouts`` layouts; the Markdown shows layout 0's), the policy agreement (mean, min;
:func:`pmirl.metrics.policy_agreement`, ties in the true Q count as agreement), and the fitted
and the truth's log likelihood (the truth's is maximised over eta in the ``eta-estimated``
setting). Where ``ll_fit >= ll_truth`` the optimiser did its job and a wrong discount means the
data do not determine it (the thesis's own explanation of its 0.54). That explanation is also
measured directly and without eta: :func:`policy_equivalent_set` lists every parameter set on a
grid whose greedy policy is the expert's on every state, and the table prints each parameter's
range over that set ("same policy as the truth").

Rewards in the tables: ``r_m / max_m |r_m|``, so that the thesis's display (largest reward 1) and
ours compare directly, in both settings. The CSV/JSON also hold the normalised rewards
(``sum |r| = 1``), the raw fitted values and eta.

Defaults and why:

- ``objects="nearest"``: the thesis's agent "only considers the closest object in each module";
  ``"sum"`` (every object contributes) is available for comparison.
- ``ties="all"``: with 4 moves and Manhattan distances, a quarter to a half of the states have
  two equally good moves (an object diagonal from the agent). A lowest-index tie-break
  (``ties="lowest"``) makes the expert's choice there depend on the action order, and the
  likelihood then favours parameters that break those ties the same way; with ``"all"`` each
  tied optimal action is demonstrated once, so the truth maximises the likelihood as eta grows
  (:func:`pmirl.gridworld.layout.expert_demonstrations`).
- ``eta_max=1000``: a greedy expert is the ``eta -> infinity`` limit, so eta runs to its bound;
  with ``eta_max=100`` the small Q differences of a module with discount 0.1 are not expressed
  and agreement on Task 2 drops to about 0.97-0.99.

CLI (the lead's ``pmirl reproduce table-4.1``) maps onto :class:`Config` and :func:`run`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from pmirl import report as _common
from pmirl.experiments.registry import ExperimentResult
from pmirl.fitting import METHODS, FitResult, fit
from pmirl.fitting.batched import batch_objectives
from pmirl.fitting.batched_cmaes import fit_cmaes_batched
from pmirl.fitting.intervals import profile_intervals
from pmirl.fitting.pool import thread_safe
from pmirl.gridworld.equivalence import policy_equivalent_set
from pmirl.gridworld.layout import (
    TIE_RULES,
    expert_demonstrations,
    grid_features,
    random_layout,
)
from pmirl.metrics import policy_agreement
from pmirl.model import ModularModel
from pmirl.modules import OBJECT_MODES, Module
from pmirl.objective import Objective
from pmirl.parallel import map_units, no_progress
from pmirl.report import fmt, markdown_table, spawn_seeds, write_csv, write_json
from pmirl.thesis import TABLE_4_1_RECOVERED as THESIS_RECOVERED
from pmirl.thesis import TABLE_4_1_TASKS as THESIS_TASKS

SETTINGS = ("eta-estimated", "eta-fixed")
SETTING_LABELS = {"eta-estimated": "eta estimated", "eta-fixed": "eta = 1 (thesis)"}
CSV_COLUMNS = (
    "task",
    "setting",
    "parameter",
    "truth",
    "thesis",
    "mean",
    "std",
    "min",
    "max",
    "n_layouts",
    "interval_low",
    "interval_high",
    "interval_layout",
    "equivalent_low",
    "equivalent_high",
    "agreement_mean",
    "agreement_min",
    "eta_mean",
    "ll_fit_mean",
    "ll_truth_mean",
)


@dataclass
class Config:
    """Settings of the Table 4.1 reproduction (defaults: the thesis's).

    Attributes:
        size: grid side (thesis: 20).
        n_objects: objects per module (thesis: 5).
        n_layouts: random layouts per task (seeded from ``seed``; the same layouts for every task).
        tasks: true ``(r_1..r_M, gamma_1..gamma_M)`` per task (thesis: :data:`THESIS_TASKS`).
        objects: ``"nearest"`` (thesis, default) or ``"sum"``, for the expert and the fit.
        ties: greedy expert's ties, ``"all"`` (default) or ``"lowest"`` (module docstring).
        moves: 4 or 8 grid moves (the metric is the move set's shortest path).
        seed: master seed (layouts and optimizer seeds are spawned from it).
        method: ``"cmaes"`` (thesis) or ``"lbfgs"``.
        restarts: CMA-ES restarts (IPOP). 0 suffices with ``objects="nearest"`` (the fit's
            likelihood reaches the truth's on every task and layout); with ``"sum"`` one
            Task 2 layout in ten stalls in a local optimum (agreement 0.935) unless
            ``restarts=2`` (then agreement 1 everywhere, about 3x the fitting time).
        batched: with ``method="cmaes"`` and no restarts, fit every setting's layouts at once
            with the compiled CMA-ES (:func:`pmirl.fitting.batched_cmaes.fit_cmaes_batched`,
            default); False: pycma one fit at a time.
        eta_max: bound on eta in the ``eta-estimated`` setting.
        settings: which of :data:`SETTINGS` to run.
        intervals: ``"profile"`` or None.
        interval_layouts: profile intervals and policy-equivalent sets for the first this many
            layouts of each task (the Markdown shows layout 0's).
        n_grid: profile grid points per parameter.
        level: interval coverage.
        equivalence_grid: grid points per axis of :func:`policy_equivalent_set` (0: skip it).
    """

    size: int = 20
    n_objects: int = 5
    n_layouts: int = 10
    tasks: tuple[tuple[float, ...], ...] = THESIS_TASKS
    objects: str = "nearest"
    ties: str = "all"
    moves: int = 4
    seed: int = 0
    method: str = "cmaes"
    restarts: int = 0
    batched: bool = True
    eta_max: float = 1000.0
    settings: tuple[str, ...] = SETTINGS
    intervals: str | None = "profile"
    interval_layouts: int = 1
    n_grid: int = 11
    level: float = 0.95
    equivalence_grid: int = 41

    def __post_init__(self) -> None:
        self.tasks = tuple(tuple(float(v) for v in t) for t in self.tasks)
        self.settings = tuple(self.settings)
        if not self.tasks:
            raise ValueError("tasks is empty")
        for i, task in enumerate(self.tasks):
            if len(task) < 2 or len(task) % 2:
                raise ValueError(f"task {i + 1} must list (r_1..r_M, gamma_1..gamma_M), got {task}")
            if len(task) != len(self.tasks[0]):
                raise ValueError("all tasks must have the same number of modules")
            m = len(task) // 2
            if any(not 0.0 <= g <= 1.0 for g in task[m:]):
                raise ValueError(f"task {i + 1}: discounts must lie in [0, 1], got {task[m:]}")
            if any(abs(r) > 1.0 for r in task[:m]):
                raise ValueError(f"task {i + 1}: rewards must lie in [-1, 1], got {task[:m]}")
        if self.objects not in OBJECT_MODES:
            raise ValueError(f"objects must be one of {OBJECT_MODES}, got '{self.objects}'")
        unknown = [s for s in self.settings if s not in SETTINGS]
        if unknown or not self.settings:
            raise ValueError(f"settings must be a non-empty subset of {SETTINGS}, got {unknown}")
        if self.intervals not in (None, "profile"):
            raise ValueError(f"intervals must be 'profile' or None, got '{self.intervals}'")
        if self.n_layouts < 1:
            raise ValueError(f"n_layouts must be >= 1, got {self.n_layouts}")
        if self.ties not in TIE_RULES:
            raise ValueError(f"ties must be one of {TIE_RULES}, got '{self.ties}'")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got '{self.method}'")
        if self.moves not in (4, 8):
            raise ValueError(f"moves must be 4 or 8, got {self.moves}")
        if self.equivalence_grid and self.equivalence_grid < 2:
            raise ValueError(f"equivalence_grid must be 0 or >= 2, got {self.equivalence_grid}")

    @property
    def fits_batched(self) -> bool:
        """Whether the fits run as batches (:attr:`batched`, CMA-ES without restarts)."""
        return self.batched and self.method == "cmaes" and not self.restarts

    def thesis_values(self, task_index: int) -> tuple[float, ...] | None:
        """The thesis's recovered values for task ``task_index`` if it is one of the thesis's."""
        task = self.tasks[task_index]
        for truth, recovered in zip(THESIS_TASKS, THESIS_RECOVERED, strict=True):
            if len(task) == len(truth) and np.allclose(task, truth):
                return recovered
        return None

    @property
    def n_modules(self) -> int:
        return len(self.tasks[0]) // 2

    @property
    def module_names(self) -> tuple[str, ...]:
        return tuple(f"module{i + 1}" for i in range(self.n_modules))

    @property
    def parameter_labels(self) -> tuple[str, ...]:
        m = self.n_modules
        return tuple(f"r{i + 1}" for i in range(m)) + tuple(f"gamma{i + 1}" for i in range(m))


def _models(config: Config) -> dict[str, ModularModel]:
    modules = tuple(Module(n, objects=config.objects) for n in config.module_names)
    out = {"truth": ModularModel(modules)}
    if "eta-estimated" in config.settings:
        out["eta-estimated"] = ModularModel(modules, estimate_eta=True, eta_max=config.eta_max)
    if "eta-fixed" in config.settings:
        out["eta-fixed"] = ModularModel(modules, estimate_eta=False, eta=1.0)
    return out


def _truth_log_likelihood(objective: Objective, model: ModularModel, task) -> float:
    """The truth's log likelihood; with eta estimated, maximised over eta within the bounds.

    Evaluated one parameter vector at a time, by the compiled function the fit's end point used.
    """
    m = len(task) // 2
    rewards, discounts = np.array(task[:m]), np.array(task[m:])
    if not model.estimate_eta:
        return objective.values_at(model.pack(rewards, discounts))[0]
    top = model.eta_max / max(np.abs(rewards).max(), 1e-12)

    def cost(log_eta: float) -> float:
        theta = model.pack(rewards, discounts, eta=float(np.exp(log_eta)))
        return -objective.values_at(theta)[0]

    res = minimize_scalar(
        cost, bounds=(np.log(1e-2), np.log(top)), method="bounded", options={"xatol": 1e-3}
    )
    return -min(float(res.fun), cost(np.log(top)))


def _fit_one(
    config: Config,
    model: ModularModel,
    demos,
    q_true,
    features,
    seed: int,
    task,
    want_intervals: bool,
    done: FitResult | None = None,
) -> dict:
    """One fit's record; ``done``: the fit's result from a batch (else it is fitted here)."""
    objective = Objective(model, demos)
    result = done or fit(
        model,
        demos,
        method=config.method,
        random_state=seed,
        objective=objective,
        **({"restarts": config.restarts} if config.method == "cmaes" else {}),
    )
    normalized = result.normalized_rewards
    scale = np.abs(normalized).max()
    max_scaled = normalized / scale if scale > 0 else normalized
    record = {
        "values": [float(v) for v in (*max_scaled, *result.discounts)],
        "normalized_rewards": normalized.tolist(),
        "raw_params": result.params.tolist(),
        "eta": result.eta,
        "agreement": policy_agreement(q_true, model.q_values(result.params, features)),
        "ll_fit": result.log_likelihood,
        "ll_truth": _truth_log_likelihood(objective, model, task),
        "n_evaluations": result.n_evaluations,
        "fit_seconds": result.wall_time,
        "message": result.message,
        "at_bounds": result.at_bounds(),
    }
    if want_intervals:
        names = model.parameter_names
        if model.estimate_eta:
            # Scaled rewards (eta * r) have no interval worth showing; profile the discounts.
            names = tuple(n for n in names if n.endswith(".discount"))
        intervals, _ = profile_intervals(
            objective, result.params, names=list(names), level=config.level, n_grid=config.n_grid
        )
        # Parameter order: module rewards then discounts, labelled like the table.
        ordered = [f"{n}.reward" for n in config.module_names] + [
            f"{n}.discount" for n in config.module_names
        ]
        record["intervals"] = {
            label: list(intervals[name]) if name in names else None
            for label, name in zip(config.parameter_labels, ordered, strict=True)
        }
    return record


def _summaries(config: Config, records: dict) -> list[dict]:
    rows = []
    for t, task in enumerate(config.tasks):
        thesis = config.thesis_values(t) or [None] * len(task)
        equivalent = records[t]["equivalent"][0] if records[t]["equivalent"] else None
        for setting in config.settings:
            recs = records[t][setting]
            values = np.array([r["values"] for r in recs])  # [L, 2M]
            agreement = np.array([r["agreement"] for r in recs])
            first = recs[0] if "intervals" in recs[0] else None
            for j, label in enumerate(config.parameter_labels):
                interval = first["intervals"][label] if first else None
                eq = equivalent["ranges"][label] if equivalent else None
                rows.append(
                    {
                        "task": t + 1,
                        "setting": setting,
                        "parameter": label,
                        "truth": task[j],
                        "thesis": thesis[j],
                        "mean": float(values[:, j].mean()),
                        "std": float(values[:, j].std()),
                        "min": float(values[:, j].min()),
                        "max": float(values[:, j].max()),
                        "n_layouts": len(recs),
                        "interval_low": interval[0] if interval else None,
                        "interval_high": interval[1] if interval else None,
                        "interval_layout": 0 if first else None,
                        "equivalent_low": eq[0] if eq else None,
                        "equivalent_high": eq[1] if eq else None,
                        "agreement_mean": float(agreement.mean()),
                        "agreement_min": float(agreement.min()),
                        "eta_mean": float(np.mean([r["eta"] for r in recs])),
                        "ll_fit_mean": float(np.mean([r["ll_fit"] for r in recs])),
                        "ll_truth_mean": float(np.mean([r["ll_truth"] for r in recs])),
                    }
                )
    return rows


def _interval_cell(low, high) -> str:
    return "—" if low is None else f"[{low:.2f}, {high:.2f}]"


def _setting_rows(config: Config, t: int, task_rows: list[dict], setting: str) -> list[list]:
    """Our estimates of one task in one setting: mean ± std, range, profile interval."""
    m = config.n_modules
    sel = [r for r in task_rows if r["setting"] == setting]
    lab = SETTING_LABELS[setting]
    agree = f"{sel[0]['agreement_mean']:.4f} ({sel[0]['agreement_min']:.4f})"
    ll = f"{sel[0]['ll_fit_mean']:.1f} / {sel[0]['ll_truth_mean']:.1f}"
    out = [
        [
            f"{t + 1}",
            f"ours, {lab}: mean ± std",
            *[f"{r['mean']:.2f} ± {r['std']:.2f}" for r in sel],
            agree,
            ll,
        ],
        [f"{t + 1}", "  min – max", *[f"{r['min']:.2f} – {r['max']:.2f}" for r in sel], "", ""],
    ]
    if sel[0]["interval_layout"] is not None:
        cells = [
            "—"
            if setting == "eta-estimated" and j < m
            else _interval_cell(r["interval_low"], r["interval_high"])
            for j, r in enumerate(sel)
        ]
        out.append([f"{t + 1}", f"  {config.level:.0%} profile interval, layout 0", *cells, "", ""])
    return out


def _task_rows(config: Config, t: int, task: tuple, rows: list[dict]) -> list[list]:
    """The table rows of one task: truth, thesis, the same-policy set, ours per setting."""
    labels = config.parameter_labels
    task_rows = [r for r in rows if r["task"] == t + 1]
    table = [[f"{t + 1}", "ground truth", *[fmt(v, 2) for v in task], "", ""]]
    if config.thesis_values(t):
        thesis = [fmt(v, 2) for v in config.thesis_values(t)]
        table.append([f"{t + 1}", "thesis, recovered", *thesis, "", ""])
    first = task_rows[: len(labels)]
    if first[0]["equivalent_low"] is not None:
        step = 1.0 / (config.equivalence_grid - 1)
        cells = [_interval_cell(r["equivalent_low"], r["equivalent_high"]) for r in first]
        label = f"same policy as the truth, layout 0 (grid steps {2 * step:.3g} / {step:.3g})"
        table.append([f"{t + 1}", label, *cells, "", ""])
    for setting in config.settings:
        table += _setting_rows(config, t, task_rows, setting)
    return table


def _markdown(config: Config, rows: list[dict], wall: float) -> str:
    labels = config.parameter_labels
    header = [
        "Task",
        "Row",
        *[lab.replace("gamma", "γ") for lab in labels],
        "agreement mean (min)",
        "ll fit / truth",
    ]
    table = []
    for t, task in enumerate(config.tasks):
        table += _task_rows(config, t, task, rows)
    notes = [
        "# Table 4.1 — parameter recovery in the gridworld (thesis section 4.1.1)\n",
        f"{config.size}x{config.size} grid, {config.n_modules} modules x {config.n_objects} "
        f"objects, {config.n_layouts} random layouts per task (seed {config.seed}), "
        f"{config.moves} moves, objects = `{config.objects}`, greedy expert on all states "
        f"(ties = `{config.ties}`), optimizer `{config.method}`"
        + (" (compiled, each setting's fits as one batch)" if config.fits_batched else "")
        + f", eta_max = {config.eta_max:g}. "
        f"Wall time {wall:.1f} s.\n",
        markdown_table(table, header),
        "",
        "- Rewards are shown as r / max|r| (the thesis's display: largest reward 1) in both "
        "settings; with eta estimated they are only identified up to scale.",
        "- Agreement: share of all states where the fitted model's best move is a true best "
        "move (ties in the true Q count as agreement).",
        "- 'll fit / truth': mean log likelihood of the fit and of the true parameters (with eta "
        "estimated, the truth at its best eta within the bound). fit >= truth: the optimiser "
        "found at least the truth's likelihood, so a miss is a parameter the data do not "
        "determine, not a failed search.",
        "- 'same policy as the truth': the range of each parameter over all grid parameter sets "
        "(rewards / max|r| and discounts on a grid, steps shown for rewards / discounts) whose "
        "greedy policy equals the expert's on every state: the thesis's 'range of parameters "
        "[that] can explain the same observed policy', measured directly and independent of "
        "eta. On a grid, so a slight underestimate of the range: any fit with agreement 1 is in "
        "the set too.",
        f"- Profile intervals: layout 0 of each task, {config.n_grid} grid points per parameter "
        "plus the estimate, crossings interpolated linearly; with eta estimated only the "
        "discounts are profiled (the rewards' scale is eta's). They are conditional on the eta "
        "bound: a greedy expert is the eta -> infinity limit, and where small Q differences "
        "matter (Task 2, gamma2 = 0.1) the likelihood at bounded eta prefers larger margins, so "
        "the interval can exclude a truth that reproduces the policy exactly; the "
        "'same policy' row is the eta-free statement.",
    ]
    return "\n".join(notes) + "\n"


def _task_jobs(config: Config, models, task, t: int, layouts) -> list[tuple]:
    """The work of one task: per layout its fits (one per setting) and, for the first
    ``interval_layouts`` layouts, the policy-equivalent set: ``(kind, t, i, setting, inputs)``."""
    truth_model = models["truth"]
    m = config.n_modules
    theta_true = truth_model.pack(task[:m], task[m:])
    jobs = []
    for i, layout in enumerate(layouts):
        features = grid_features(layout)
        q_true = truth_model.q_values(theta_true, features)
        detailed = i < config.interval_layouts
        if detailed and config.equivalence_grid:
            jobs.append(("equivalent", t, i, None, (features, q_true)))
        demos = expert_demonstrations(
            layout, truth_model, theta_true, policy="greedy", ties=config.ties
        )
        profile = config.intervals == "profile" and detailed
        jobs += [("fit", t, i, s, (demos, q_true, features, profile)) for s in config.settings]
    return jobs


def _run_job(config: Config, models, layouts, seeds, advance, job: tuple, done=None):
    """One job: a fit's record (``done``: its batch's result, if any), a policy-equivalent set,
    or a batch of one setting's fits (:func:`_fit_batch`)."""
    kind, t, i, setting, inputs = job
    if kind == "equivalent":
        features, q_true = inputs
        return policy_equivalent_set(
            models["truth"], features, q_true, n_grid=config.equivalence_grid
        )
    layout_seeds, fit_seeds = seeds
    if kind == "batch":
        return _fit_batch(models[setting], inputs, fit_seeds)
    demos, q_true, features, profile = inputs
    rec = _fit_one(
        config,
        models[setting],
        demos,
        q_true,
        features,
        fit_seeds[i],
        config.tasks[t],
        profile,
        done,
    )
    rec["layout"] = {"seed": layout_seeds[i], "objects": [c.tolist() for c in layouts[i].objects]}
    rec["n_decisions"] = len(demos)
    advance(description=f"Table 4.1: task {t + 1}")
    return rec


def _table_unit(unit: tuple, seed: int = 0, advance=no_progress):
    """One job of :func:`_run_job` as a work unit (:func:`pmirl.parallel.map_units`):
    ``unit = (config, models, layouts, seeds, job, done)``; its seeds are the layout's
    (``seed``, the unit's, is not used), so the result is the same wherever it runs."""
    config, models, layouts, seeds, job, done = unit
    return _run_job(config, models, layouts, seeds, advance, job, done)


def _fit_batch(model: ModularModel, jobs: list[tuple], fit_seeds) -> list[FitResult]:
    """The fit jobs of one setting at once (:func:`fit_cmaes_batched`, the layouts' seeds);
    objectives of different specialisations (:attr:`pmirl.objective.Objective.spec`) go into
    batches of their own."""
    objectives = batch_objectives(model, [job[4][0] for job in jobs])
    groups: dict = {}
    for k, objective in enumerate(objectives):
        groups.setdefault(objective.spec, []).append(k)
    results: list = [None] * len(jobs)
    for members in groups.values():
        done = fit_cmaes_batched(
            [objectives[k] for k in members], random_state=[fit_seeds[jobs[k][2]] for k in members]
        )
        for k, result in zip(members, done, strict=True):
            results[k] = result
    return results


def _map_jobs(config: Config, models, layouts, seeds, advance, jobs, done) -> list:
    """Run ``jobs`` (``done``: batch results by fit key) as :func:`pmirl.parallel.map_units`
    units: in a pool of threads on the cores (CMA-ES with restarts: one at a time), or inside a
    :func:`pmirl.parallel.cluster` block on that cluster."""
    units = {job[:4]: (config, models, layouts, seeds, job, done.get(job[:4])) for job in jobs}
    steps = {key: int(key[0] == "fit") for key in units}  # the bar counts fits
    threads = None if thread_safe(config.method, config.restarts) else 1
    mapped = map_units(_table_unit, units, advance=advance, steps=steps, threads=threads)
    return list(mapped.values())


def _all_records(config: Config, models, layouts, seeds, advance) -> dict[int, dict[str, list]]:
    """Every task's fits per setting and policy-equivalent sets: ``{t: {"equivalent": [...],
    setting: [record per layout]}}``.

    Two stages of independent jobs (:func:`_map_jobs`), seeded per layout, so the records do
    not depend on where they run: first the policy-equivalent sets and, with
    :attr:`Config.fits_batched`, each setting's fits as one batch; then every fit's record
    (from its batch's result, or fitted there one at a time).
    """
    jobs = [
        j
        for t, task in enumerate(config.tasks)
        for j in _task_jobs(config, models, task, t, layouts)
    ]
    fits = [job for job in jobs if job[0] == "fit"]
    first = [job for job in jobs if job[0] == "equivalent"]
    if config.fits_batched:
        by_setting = {s: [job for job in fits if job[3] == s] for s in config.settings}
        first = [("batch", None, None, s, by_setting[s]) for s in config.settings] + first
    done = _map_jobs(config, models, layouts, seeds, advance, first, {})
    batches = {
        job[:4]: result
        for batch, results in zip(first, done, strict=True)
        if batch[0] == "batch"
        for job, result in zip(batch[4], results, strict=True)
    }
    records = {
        t: {"equivalent": [], **{s: [] for s in config.settings}} for t in range(len(config.tasks))
    }
    for (_, t, *_), result in zip(first, done, strict=True):
        if t is not None:
            records[t]["equivalent"].append(result)
    for (_, t, _, setting, _), result in zip(
        fits, _map_jobs(config, models, layouts, seeds, advance, fits, batches), strict=True
    ):
        records[t][setting].append(result)
    return records


def run(config: Config | None, out: Path | str, progress: bool = True) -> ExperimentResult:
    """Run the reproduction and write ``table-4.1.{md,csv,json}`` into ``out``.

    Args:
        config: the settings (None: :class:`Config()`, the thesis's).
        out: output folder (created).
        progress: show a rich progress bar.

    Returns:
        ``{"config", "rows" (the CSV rows), "tasks" (per task: per-layout fit records of each
        setting and the policy-equivalent sets), "wall_time_s", "files"}``.
    """
    config = config or Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    models = _models(config)
    layout_seeds = spawn_seeds(config.seed, config.n_layouts)
    fit_seeds = spawn_seeds(config.seed + 1, config.n_layouts)
    layouts = [
        random_layout(
            config.size,
            config.n_modules,
            config.n_objects,
            s,
            moves=config.moves,
            module_names=config.module_names,
        )
        for s in layout_seeds
    ]
    total = len(config.tasks) * config.n_layouts * len(config.settings)
    with _common.progress(total, "Table 4.1", progress) as advance:
        records = _all_records(config, models, layouts, (layout_seeds, fit_seeds), advance)
    rows = _summaries(config, records)
    wall = time.perf_counter() - start
    files = {
        "md": out / "table-4.1.md",
        "csv": out / "table-4.1.csv",
        "json": out / "table-4.1.json",
    }
    files["md"].write_text(_markdown(config, rows, wall))
    write_csv(files["csv"], rows, CSV_COLUMNS)
    result = {
        "config": asdict(config),
        "rows": rows,
        "tasks": {f"task{t + 1}": records[t] for t in records},
        "wall_time_s": wall,
        "files": {k: str(v) for k, v in files.items()},
    }
    write_json(files["json"], result)
    return ExperimentResult("table-4.1", result, files)
