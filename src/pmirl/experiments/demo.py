"""``pmirl demo``: the whole pipeline on a small simulated study (or on given data), one report.

Without data (the default) the demo

1. **simulates** a small study (:func:`pmirl.navigation.simulate.simulate_study`): ``n_subjects``
   synthetic subjects walk ``n_trials`` generated scenes in each of the four tasks, with known
   parameters: the thesis's Figure 4.4 normalised rewards and discounts and the confidences of
   :data:`pmirl.navigation.simulate.DEFAULT_ETA` (no between-subject jitter unless ``jitter=True``);
2. **writes** it to ``out/data/`` in both formats (``vr-walking/`` and ``table/``, plus
   ``truth.json``, :func:`pmirl.navigation.simulate.write_study`) and **reads it back** with
   :func:`pmirl.data.io.read_trials` (the table, no cut-offs; the vr-walking copy is read too,
   without cut-offs, and compared with it);
3. **fits** the modular model per task, pooled over subjects, and **evaluates** the modular,
   Reflex and Random agents (angular difference and log likelihood, thesis Table 4.2; in sample
   and cross-validated over trials, :func:`pmirl.navigation.evaluate.evaluate_decisions`);
4. draws **Figures 4.4 and 4.5** (:mod:`pmirl.experiments.figure_4_4`,
   :mod:`pmirl.experiments.figure_4_5`) and, when those modules exist and ``other_figures``,
   Figures 4.6 and 4.7;
5. writes ``out/report.md``: the tables, the figures (relative links), the *true* parameters
   beside the recovered ones and the recovery error; ``out/demo.json`` holds every number.

With ``data`` it does the same on that folder (any format :func:`read_trials` reads, with the
format's default cut-offs), with the thesis's values beside ours instead of a truth column. A
simulated study's root folder (holding ``table/`` and ``truth.json``) is accepted too: its
truth is then shown.

``quick=True`` shrinks everything (1 subject, 1 trial per task, no cross-validation, 1 walk
per trial, fewer optimizer starts, no Figures 4.6/4.7) for a smoke test of a few seconds.

Recovery caveats the report spells out: a module whose true reward is about 0 (task 1's target
and obstacle, task 2's target) has an unidentifiable discount (any discount explains a zero
reward); discounts on the bounds [0.1, 0.9] are one-sided; eta and the path discount trade off
against each other in the path-only task.
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pmirl._spawn import Prestarted, SpawnError
from pmirl.data.io import read_trials
from pmirl.experiments import registry
from pmirl.experiments.registry import ExperimentResult
from pmirl.fitting import METHODS
from pmirl.fitting.pool import default_threads, thread_map
from pmirl.fitting.result import model_to_dict
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.evaluate import EvalSettings, evaluation_table, n_fits
from pmirl.navigation.evaluate import _evaluate_task as evaluate_task
from pmirl.navigation.fit import TaskFit, navigation_model
from pmirl.navigation.recovery import (
    IDENTIFIABLE_REWARD,
    recovery_rows,
    recovery_summary,
    truth_by_task,
)
from pmirl.navigation.simulate import DEFAULT_ETA, THESIS_PARAMETERS, write_study
from pmirl.navigation.synthetic import StudySize, SubjectSpread
from pmirl.parallel import map_units
from pmirl.population.demo_fit import demo_lines, demo_posterior, skip_reason
from pmirl.report import cells, fmt, markdown_table, spawn_seeds, to_jsonable, write_json
from pmirl.report import progress as progress_bar
from pmirl.thesis import TASK_NAMES

FIGURES = ("figure-4.4", "figure-4.5")
"""Figures drawn from the demo's own fits (registry names)."""
OTHER_FIGURES = ("figure-4.6", "figure-4.7")
"""Figures drawn when time allows (registry names); they fit on their own."""
OTHER_FIGURE_OPTIONS = {
    "figure-4.6": {"grid_step": 0.05, "n_starts": 3, "n_concavity_points": 5},
    "figure-4.7": {"n_starts": 3},
}
"""Lighter settings the demo gives Figures 4.6 and 4.7 (where their Config has the field):
a 0.05 weight grid instead of 0.02, 3 L-BFGS starts instead of 8."""

DEFAULTS = {
    False: {
        "n_subjects": 3,
        "n_trials": 4,
        "n_folds": 3,
        "walks_per_trial": 1,
        "n_starts": 6,
        "cv_starts": 3,
        "other_figures": True,
    },
    True: {
        "n_subjects": 1,
        "n_trials": 1,
        "n_folds": 0,
        "walks_per_trial": 1,
        "n_starts": 2,
        "cv_starts": 2,
        "other_figures": False,
    },
}
"""The settings left at None take these values, by ``quick``."""


@dataclass
class Config:
    """Settings of the demo (module docstring); None fields take :data:`DEFAULTS` by ``quick``.

    Attributes:
        data: a data folder to analyse; None simulates a study.
        quick: the small smoke-test version.
        seed: master seed (simulation, fits, folds, walks).
        n_subjects: synthetic subjects (default 3; quick 1).
        n_trials: trials per subject and task (default 4; quick 1).
        tasks: tasks to simulate (None: 1 to 4) or, with ``data``, to read (None: all).
        jitter: let the synthetic subjects' parameters scatter around the thesis's
            (:meth:`pmirl.navigation.simulate.SyntheticSubject.draw`); the truth shown is
            then the mean over subjects.
        method: optimizer of the in-sample fits (``"lbfgs"``, multi-start, default: it finds
            the same optimum as CMA-ES here in a quarter of the time; ``"cmaes"``: the thesis's).
        n_starts: L-BFGS starts of the in-sample fits (default 6; quick 2).
        n_folds: cross-validation folds over trials (default 3; quick 0: in sample only);
            lowered to the number of trials of a task when it has fewer.
        cv_starts: L-BFGS starts of each fold's fit (default 3; quick 2).
        walks_per_trial: softmax walks of each agent per human trial in the figures
            (default 1; quick 1).
        other_figures: also draw Figures 4.6 and 4.7 when their modules exist (default True;
            quick False).
        subjects: with ``data``, the subjects to read (None: all).
        drop_first / drop_last: with ``data``, samples cut from each trial (None: the thesis's
            5 and 15; a simulated study is read without cut-offs).
        dpi: resolution of the PNGs.
    """

    data: Path | None = None
    quick: bool = False
    seed: int = 0
    n_subjects: int | None = None
    n_trials: int | None = None
    tasks: tuple[int, ...] | None = None
    jitter: bool = False
    method: str = "lbfgs"
    n_starts: int | None = None
    n_folds: int | None = None
    cv_starts: int | None = None
    walks_per_trial: int | None = None
    other_figures: bool | None = None
    subjects: tuple[str, ...] | None = None
    drop_first: int | None = None
    drop_last: int | None = None
    dpi: int = 110

    def __post_init__(self) -> None:
        if self.data is not None:
            self.data = Path(self.data)
        if self.tasks is not None:
            self.tasks = tuple(int(t) for t in self.tasks)
            if not self.tasks:
                raise ValueError("Config: tasks is empty")
        if self.subjects is not None:
            self.subjects = tuple(str(s) for s in self.subjects)
        if self.method not in METHODS:
            raise ValueError(f"Config: method must be one of {METHODS}, got {self.method!r}")
        for name in ("n_subjects", "n_trials", "n_starts", "cv_starts", "walks_per_trial"):
            value = getattr(self, name)
            if value is not None and int(value) < 1:
                raise ValueError(f"Config: {name} must be >= 1, got {value}")
        if self.n_folds is not None and (self.n_folds < 0 or self.n_folds == 1):
            raise ValueError(f"Config: n_folds must be 0 (none) or >= 2, got {self.n_folds}")

    def resolved(self) -> dict:
        """The effective settings (None fields filled from :data:`DEFAULTS`)."""
        out = dataclasses.asdict(self)
        for key, value in DEFAULTS[bool(self.quick)].items():
            if out.get(key) is None:
                out[key] = value
        return out


# ----- data -----------------------------------------------------------------------------------


def simulate(settings: dict, out: Path) -> tuple[list, dict, dict]:
    """Simulate, write (both formats) and read back the study; returns ``(trials, truth,
    info)`` with the paths and the round-trip check in ``info``."""
    size = StudySize(n_subjects=settings["n_subjects"], n_trials=settings["n_trials"])
    spread = None if settings["jitter"] else SubjectSpread(reward=0.0, discount=0.0, eta=0.0)
    trials, truth = size.simulate(
        settings["tasks"] or (1, 2, 3, 4), settings["seed"], spread=spread
    )
    paths = write_study(trials, truth, out / "data")
    table_dir = paths["samples"].parent
    # simulated walks have no start-up or end artefacts: both copies are read without cut-offs
    read, report = read_trials(table_dir, drop_first=0, drop_last=0)
    vr, _ = read_trials(paths["vr_walking"], drop_first=0, drop_last=0)
    info = {
        "paths": {k: str(v) for k, v in paths.items()},
        "read_from": str(table_dir),
        "cutoffs": [0, 0],
        "read_report": report.summary(),
        "roundtrip": roundtrip_check(read, vr),
        "n_simulated": len(trials),
    }
    return read, truth, info


def roundtrip_check(table: list, vr: list) -> dict:
    """Compare the trials read from the table and the vr-walking copies of one study."""
    key = {(t.subject, t.trial): t for t in vr}
    worst, missing, counts = 0.0, 0, 0
    for t in table:
        other = key.get((t.subject, t.trial))
        if other is None or other.n_samples != t.n_samples:
            missing += 1
            continue
        worst = max(worst, float(np.abs(other.position - t.position).max()))
        counts += int(
            np.array_equal(other.target_removed_at, t.target_removed_at)
            and np.array_equal(other.obstacle_removed_at, t.obstacle_removed_at)
        )
    return {
        "n_table": len(table),
        "n_vr_walking": len(vr),
        "unmatched": missing,
        "max_position_difference_m": worst,
        "same_removals": counts,
    }


def _truth_path(path: Path) -> Path | None:
    """The ``truth.json`` of a simulated study given as ``--data`` (in it or beside it)."""
    candidates = (path / "truth.json", path.parent / "truth.json")
    return next((p for p in candidates if path.is_dir() and p.is_file()), None)


def _given_data(path: Path) -> tuple[Path, dict | None]:
    """The folder to read for ``--data`` and its truth, when it is a simulated study."""
    truth_path = _truth_path(path)
    truth = json.loads(truth_path.read_text()) if truth_path else None
    if (
        path.is_dir()
        and (path / "table").is_dir()
        and not any(path.glob("*.data"))
        and not any(path.glob("samples.*"))
    ):
        return path / "table", truth
    return path, truth


# ----- tables ---------------------------------------------------------------------------------


def recovery_table(rows: list[dict], label: str) -> str:
    """Markdown: per task and module, the reference (``label``: "true" or "thesis") beside the
    recovered reward and discount, and their differences."""
    out = []
    for r in rows:
        note = ""
        if r["identifiable"] is False:
            note = " †"
        if r["discount_at_bound"]:
            note += " ‡"
        out.append(
            [
                f"{r['task']}: {TASK_NAMES.get(r['task'], '')}",
                r["module"],
                *cells(r, 3, "reference_reward", "reward", "reward_error", "reference_discount"),
                fmt(r["discount"], 3) + note,
                fmt(r["discount_error"], 3),
            ]
        )
    diff = "error" if label == "true" else "ours − thesis"
    return markdown_table(
        out,
        [
            "task",
            "module",
            f"{label} reward",
            "recovered reward",
            diff,
            f"{label} discount",
            "recovered discount",
            diff,
        ],
    )


def eta_table(fits: dict[int, TaskFit], reference: dict[int, dict], label: str) -> str:
    """Markdown: per task, the reference eta (when known) beside the recovered eta and the
    fit's log likelihood."""
    out = []
    for task, fit in sorted(fits.items()):
        ref = reference.get(task, {}).get("eta")
        out.append(
            [
                f"{task}: {TASK_NAMES.get(task, '')}",
                fmt(ref, 1),
                fmt(fit.eta, 1),
                "—" if ref is None else f"{fit.eta / ref:.2f}",
                str(fit.summary.get("n_decisions")),
                fmt(fit.summary.get("log_likelihood"), 1),
                fmt(fit.summary.get("thesis_log_likelihood"), 1),
            ]
        )
    return markdown_table(
        out,
        [
            "task",
            f"{label} η",
            "recovered η",
            "ratio",
            "decisions",
            "log likelihood",
            "LL thesis (η = 1)",
        ],
    )


def data_table(per_task: dict[int, dict]) -> str:
    """Markdown: per task, subjects, trials, samples, decisions and exclusions."""
    out = []
    for task, d in sorted(per_task.items()):
        excluded = "; ".join(f"{c} {r}" for r, c in d["excluded"].items()) or "none"
        out.append(
            [
                f"{task}: {TASK_NAMES.get(task, '')}",
                str(d["n_subjects"]),
                str(d["n_trials"]),
                str(d["n_samples"]),
                str(d["n_decisions"]),
                excluded,
            ]
        )
    return markdown_table(
        out, ["task", "subjects", "trials", "samples", "decisions", "excluded samples"]
    )


# ----- other figures --------------------------------------------------------------------------


def _accepted(fn, inputs: dict) -> dict:
    """The ``inputs`` that ``fn`` takes: those it names, or all of them when it takes
    ``**kwargs`` (Figures 4.4 and 4.5 take their trials, fits and progress so)."""
    parameters = inspect.signature(fn).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return dict(inputs)
    names = {p.name for p in parameters}
    return {k: v for k, v in inputs.items() if k in names}


def _figure(name: str, fields: dict, out: Path, inputs: dict) -> dict:
    """Run the registry's experiment ``name`` with the config ``fields`` it has and the
    ``inputs`` its ``run`` takes; returns its status and files (a failure is reported)."""
    start = time.perf_counter()
    try:
        experiment = registry.get(name)
        module = experiment.load()
        known = {f.name for f in dataclasses.fields(module.Config)}
        config = experiment.config(**{k: v for k, v in fields.items() if k in known})
        extra = _accepted(module.run, inputs)
        result = experiment.run(config, out / name, progress=False, **extra)
        return {
            "status": "ok",
            "files": [str(f) for f in result.files.values()],
            "wall_time_s": time.perf_counter() - start,
            **({"table": result["table"]} if "table" in result else {}),
        }
    except Exception as error:  # noqa: BLE001 - a demo keeps going; the report says why
        return {
            "status": "failed",
            "error": f"{type(error).__name__}: {error}",
            "wall_time_s": time.perf_counter() - start,
        }


# ----- the demo -------------------------------------------------------------------------------


def _rel(path: str | Path, out: Path) -> str:
    try:
        return Path(path).resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _read(config: Config, settings: dict, out: Path, advance) -> tuple:
    """The demo's trials: simulated (and written, read back) or read from ``config.data``."""
    if config.data is None:
        trials, truth, info = simulate(settings, out)
        return trials, truth, info, Path(info["read_from"])
    data_dir, truth = _given_data(config.data)
    advance(0, description=f"reading {data_dir}")
    trials, report = read_trials(
        data_dir,
        subjects=config.subjects,
        tasks=config.tasks,
        drop_first=config.drop_first,
        drop_last=config.drop_last,
    )
    if not trials:
        raise ValueError(f"{data_dir}: no trials")
    info = {
        "read_from": str(data_dir),
        "cutoffs": [config.drop_first, config.drop_last],  # None: the reader's default
        "read_report": report.summary(),
        "notes": report.notes,
    }
    return trials, truth, info, data_dir


def _folds(trials: list, n_folds: int) -> dict[int, int]:
    """Cross-validation folds per task: ``n_folds``, at most one per trial (< 2: none)."""
    out = {}
    for task in sorted({t.task for t in trials}):
        n = len({(t.subject, t.trial) for t in trials if t.task == task})
        out[task] = min(n_folds, n) if n_folds >= 2 and n >= 2 else 0
    return out


def _eval_settings(settings: dict, folds: int, seed: int) -> EvalSettings:
    starts = {"n_starts": settings["n_starts"]} if settings["method"] == "lbfgs" else {}
    return EvalSettings(
        folds=folds,
        seed=seed,
        method=settings["method"],
        cv_method="lbfgs",
        importance=False,
        options=starts,
        cv_options={"n_starts": settings["cv_starts"]},
    )


def _fit_and_evaluate(trials, folds, settings, seed, model, advance) -> tuple[dict, dict, dict]:
    """Per task: the evaluation (Table 4.2 metrics), the pooled fit and the data counts. Each
    task is a work unit (:func:`pmirl.parallel.map_units`, on the cluster of an enclosing
    :func:`pmirl.parallel.cluster` block)."""
    evaluation, fits, per_task = {}, {}, {}
    mine = {task: [t for t in trials if t.task == task] for task in folds}
    units = {
        task: (mine[task], NavigationConfig(), model, _eval_settings(settings, n, seed))
        for task, n in folds.items()
    }
    steps = {task: unit[3].n_fits(1, len(model.modules)) for task, unit in units.items()}
    advance(0, description=f"tasks {', '.join(map(str, folds))}: fitting and evaluating")
    done = map_units(evaluate_task, units, advance=advance, steps=steps)
    for task, result in done.items():
        evaluation[str(task)] = result
        fits[task] = TaskFit.from_summary(task, result["fit"], model)
        total = result["decisions_report"]
        per_task[task] = {
            "n_subjects": len({t.subject for t in mine[task]}),
            "n_trials": len(mine[task]),
            **{k: total[k] for k in ("n_samples", "n_decisions", "excluded")},
        }
    return evaluation, fits, per_task


def _figure_fields(settings: dict, data_dir: Path, seeds, tasks: list[int]) -> dict[str, dict]:
    """The config fields the demo gives each figure of the registry."""
    common = {"data": data_dir, "dpi": settings["dpi"], "method": settings["method"]}
    walks = {"walks_per_trial": settings["walks_per_trial"]}
    return {
        "figure-4.4": {**common, **walks, "seed": seeds[1]},
        "figure-4.5": {**common, **walks, "seed": seeds[2]},
        "figure-4.6": {
            **common,
            **OTHER_FIGURE_OPTIONS["figure-4.6"],
            "seed": settings["seed"],
            "tasks": tuple(tasks),
        },
        "figure-4.7": {**common, **OTHER_FIGURE_OPTIONS["figure-4.7"], "seed": settings["seed"]},
    }


def _figures(names, fields, trials, fits, out, advance) -> tuple[dict, dict]:
    """The figures ``names`` through the registry; their results and wall times. With
    ``fits`` (:data:`FIGURES`) a figure is given the fits and advances the bar itself; with
    None (:data:`OTHER_FIGURES`, which fit on their own) it is given the trials only and
    counts one step."""
    figures, timings = {}, {}
    for name in names:
        tick = time.perf_counter()
        if name == "figure-4.7" and 4 not in {t.task for t in trials}:
            figures[name] = {
                "status": "skipped",
                "error": "Figure 4.7 needs task 4 (not in the data)",
            }
        else:
            advance(0, description=name.replace("figure-", "Figure "))
            given = fits is not None
            inputs = {"trials": trials, **({"fits": fits, "advance": advance} if given else {})}
            figures[name] = _figure(name, fields[name], out, inputs)
            if not given:
                advance()
        timings[name] = time.perf_counter() - tick
    return figures, timings


@dataclass(frozen=True)
class _Lanes:
    """The demo's three independent lanes of work after the data, run at the same time
    (:meth:`run`; ``PMIRL_THREADS=1``: one after the other):

    1. the pooled fits and their evaluation, then the figures drawn from those fits
       (:data:`FIGURES`);
    2. the figures that fit on their own: :data:`OTHER_FIGURES`;
    3. the hierarchical fit, in a process of its own that computes on one thread
       (``process``, started with the demo, :class:`pmirl._spawn.Prestarted`: its imports
       overlap the reading of the data; ``PMIRL_THREADS=1``: the fit runs there first, and
       the demo waits for it).

    Each step has its own seeds and no step reads another's results across the lanes, so the
    results do not depend on where they run (tested). The hierarchical fit always runs in its
    one-thread process (XLA sums in an order that depends on its thread count, and NUTS's trees
    follow the last digits: the posterior would otherwise differ between ``PMIRL_THREADS=1``
    and 2, and between machines). On one thread it also takes less CPU time while the lanes
    keep the other cores busy (~26 against ~40 CPU seconds on the 22-subject study, 2 cores).

    Lanes 1 and 2 share this process in two threads (:func:`pmirl.fitting.pool.thread_map`):
    XLA runs without Python's lock, so one lane's compilations and fits overlap the other's
    Python (the walks, the plots); they run in threads only with L-BFGS (CMA-ES with restarts
    reseeds NumPy's global generator).
    """

    settings: dict
    seeds: list
    model: object
    trials: list
    truth: dict | None
    folds: dict[int, int]
    fields: dict[str, dict]
    out: Path
    advance: object
    process: Prestarted | None = None

    def fitted(self) -> tuple:
        """Lane 1: ``((evaluation, fits, per_task), figures, timings)``."""
        tick = time.perf_counter()
        done = _fit_and_evaluate(
            self.trials, self.folds, self.settings, self.seeds[0], self.model, self.advance
        )
        timings = {"fit_and_evaluate": time.perf_counter() - tick}
        figures, figure_times = _figures(
            FIGURES, self.fields, self.trials, done[1], self.out, self.advance
        )
        return done, figures, {**timings, **figure_times}

    def others(self) -> tuple:
        """Lane 2: ``(figures, timings)``."""
        names = OTHER_FIGURES if self.settings["other_figures"] else ()
        return _figures(names, self.fields, self.trials, None, self.out, self.advance)

    def _posterior_args(self) -> tuple:
        """The arguments of :func:`demo_posterior` (here or in another process)."""
        s = self.settings
        return self.trials, self.truth, list(self.folds), self.out, s["quick"], s["seed"]

    def hierarchical(self) -> tuple:
        """Lane 3: ``(hierarchical, timings)``."""
        self.advance(0, description="hierarchical Bayesian fit")
        tick = time.perf_counter()
        hierarchical = demo_posterior(*self._posterior_args())
        return hierarchical, {"hierarchical": time.perf_counter() - tick}

    def spawned_hierarchical(self):
        """Lane 3 in :attr:`process` (:meth:`pmirl._spawn.Prestarted.call`): ``(future, wait)``,
        ``wait()`` waiting for it and returning what :meth:`hierarchical` does
        (``future.stop()`` ends the process)."""
        self.advance(0, description="hierarchical Bayesian fit")
        tick = time.perf_counter()
        future = self.process.call(demo_posterior, *self._posterior_args())

        def wait():
            try:
                hierarchical = future.result()
            except SpawnError as error:  # the process died: fit here instead
                warnings.warn(
                    f"{error}; running the hierarchical fit in this process (on this "
                    "process's XLA threads: its draws may differ from the one-thread process's)",
                    stacklevel=2,
                )
                return self.hierarchical()
            return hierarchical, {"hierarchical": time.perf_counter() - tick}

        return future, wait

    def run(self) -> tuple:
        """The lanes: ``(fitted, figures, hierarchical, timings)``.

        Lanes 1 and 2 run in two threads (one after the other with CMA-ES, which reseeds
        NumPy's global generator). The hierarchical fit runs in its process beside them
        (``PMIRL_THREADS=1``: before them, waited for). The results are the same (tested).
        """
        threads = None if self.settings["method"] == "lbfgs" else 1
        fits = skip_reason(self.truth, self.settings["quick"]) is None
        future, wait, third = None, None, None
        if fits and self.process is not None:
            future, wait = self.spawned_hierarchical()
            if default_threads() < 2:  # one thing at a time
                future, third = None, wait()
        elif self.process is not None:
            self.process.stop()
        try:
            first, second = thread_map(lambda lane: lane(), [self.fitted, self.others], threads)
        except BaseException:
            if future is not None:  # the demo fails: its hierarchical process is not needed
                future.stop()
            raise
        if third is None:
            third = self.hierarchical() if wait is None else wait()
        figures = {**first[1], **second[0]}
        return first[0], figures, third[0], {**first[2], **second[1], **third[1]}


LANES = 3
"""The demo's lanes of work at a time (:class:`_Lanes`: two threads and the hierarchical fit's
process). On a machine with no more cores than that, ``pmirl demo`` starts its XLA on one
thread (:func:`pmirl._affinity.start_jax_on_one_thread`): the lanes keep the cores busy, and
XLA's own threads only waited for each other (the 22-subject demo: 94 to 102 CPU seconds
against 118 to 125 on 2 cores, docs/speed.md). On more cores XLA keeps its threads, which the
lanes leave free."""

HIERARCHICAL_MODULES = ("pmirl.population.demo_fit", "pmirl.population.study", "numpyro", "arviz")
"""What the hierarchical fit's process imports while the demo reads its data."""


def _hierarchical_process(config: Config, settings: dict):
    """The one-thread process of the hierarchical fit (:class:`_Lanes`), started now (its
    imports, ~3 s, overlap the reading of the data) when
    :func:`pmirl.population.demo_fit.skip_reason` will not skip the fit. A context: the
    process, or None (``nullcontext``); leaving it ends a process never given the fit."""
    known = config.data is None or _truth_path(config.data) is not None  # not read twice
    if skip_reason({} if known else None, settings["quick"]) is not None:
        return contextlib.nullcontext()
    return Prestarted(HIERARCHICAL_MODULES, one_thread=True)


def _n_steps(settings, trials, folds, fields, model) -> int:
    """The progress bar's total: fits, the figures' steps and the report."""
    evaluations = sum(
        n_fits(1, len(model.modules), EvalSettings(n, importance=False)) for n in folds.values()
    )
    figures = 0
    for name in FIGURES:
        module = registry.get(name).load()
        figures += module.n_steps(module.Config(**fields[name]), trials, fits={0: None})
    others = len(OTHER_FIGURES) if settings["other_figures"] else 0
    return evaluations + figures + others + 1


def _reference(truth: dict | None, tasks: list[int]) -> tuple[dict, str]:
    if truth is not None:
        return truth_by_task(truth, tasks), "true"
    reference = {
        t: {"normalized_rewards": list(p["rewards"]), "discounts": list(p["discounts"])}
        for t, p in THESIS_PARAMETERS.items()
    }
    return reference, "thesis"


def _files(result: dict, out: Path, data_info: dict) -> dict[str, Path]:
    files = {"report": out / "report.md", "json": out / "demo.json"}
    for name, fig in result["figures"].items():
        for f in fig.get("files", []):
            files[f"{name}/{Path(f).name}"] = Path(f)
    for key, path in data_info.get("paths", {}).items():
        files[f"data/{key}"] = Path(path)
    return files


def run(config: Config | None, out: Path | str, progress: bool = True) -> ExperimentResult:
    """Run the demo (module docstring) and write ``out/report.md`` and ``out/demo.json``.

    The figures are the registry's experiments (:mod:`pmirl.experiments.registry`), given the
    demo's trials and fits.

    Returns:
        The result; its summary (the JSON content): ``settings``, ``data`` (source, read
        report, per-task counts), ``reference`` (truth or thesis) per task, ``fits``,
        ``recovery`` (rows and summary), ``evaluation`` (per task
        :func:`pmirl.navigation.evaluate.evaluate_decisions` results and the Markdown table),
        ``figures``, ``timings_s`` (per step; ``study_page`` is the page's, written last,
        so the page itself shows the timings without it), ``wall_time_s`` (all of it, the
        page included) and ``files``.
    """
    config = config or Config()
    settings = config.resolved()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model = navigation_model()
    seeds = spawn_seeds(settings["seed"], 4)
    with (
        _hierarchical_process(config, settings) as process,
        progress_bar(1, "pmirl demo", enabled=progress) as advance,
    ):
        advance(0, description="simulating or reading the data")
        trials, truth, data_info, data_dir = _read(config, settings, out, advance)
        timings = {"data": time.perf_counter() - start}
        folds = _folds(trials, settings["n_folds"])
        fields = _figure_fields(settings, data_dir, seeds, list(folds))
        advance.set_total(_n_steps(settings, trials, folds, fields, model))
        lanes = _Lanes(settings, seeds, model, trials, truth, folds, fields, out, advance, process)
        (evaluation, fits, per_task), figures, hierarchical, lane_times = lanes.run()
        timings.update(lane_times)
        advance(0, description="writing the report")
        reference, label = _reference(truth, list(folds))
        rows = recovery_rows(fits, reference)
        timings["total"] = time.perf_counter() - start
        result = {
            "experiment": "demo",
            "settings": {
                **to_jsonable(settings),
                "model": model_to_dict(model),
                "navigation": to_jsonable(dataclasses.asdict(NavigationConfig())),
            },
            "simulated": config.data is None,
            "data": {**data_info, "per_task": per_task},
            "reference": {"label": label, "per_task": reference},
            "fits": {str(t): f.to_dict() for t, f in fits.items()},
            "recovery": {"rows": rows, "summary": recovery_summary(rows)},
            "evaluation": {
                "tasks": evaluation,
                "table": evaluation_table({"tasks": evaluation}),
                "folds": folds,
            },
            "figures": figures,
            "hierarchical": hierarchical,
            "timings_s": timings,
            "wall_time_s": timings["total"],
        }
        files = _files(result, out, data_info)
        files["report"].write_text(report_markdown(result, fits, out))
        files["report_html"] = out / "report.html"
        result["files"] = {k: str(v) for k, v in files.items()}
        write_json(files["json"], result)
        advance(0, description="writing the study browser (report.html)")
        tick = time.perf_counter()
        _browser(out, data_dir, settings["seed"], config, (trials, data_info["read_report"]))
        # the page read the results before its own time was known: add it to them now
        timings["study_page"] = time.perf_counter() - tick
        timings["total"] = result["wall_time_s"] = time.perf_counter() - start
        files["report"].write_text(report_markdown(result, fits, out))
        write_json(files["json"], result)
        advance()
    return ExperimentResult("demo", to_jsonable(result), files)


def _browser(out: Path, data_dir: Path, seed: int, config: Config, read: tuple) -> Path:
    """The study browser of the demo's results (:func:`pmirl.browser.write_report`), given
    the demo's trials and read report ``read`` where they are every trial of the data (the
    page would read the same again), not a selection of subjects or tasks."""
    from pmirl.browser import write_report

    whole = config.subjects is None and config.tasks is None
    given = {"trials": read[0], "read_report": read[1]} if whole else {}
    return write_report(out, data=data_dir, seed=seed, **given)


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _data_section(result: dict, out: Path) -> list[str]:
    """Where the data came from (simulated: the study and its round trip)."""
    lines: list[str] = []
    settings = result["settings"]
    if result["simulated"]:
        jitter = (
            "with between-subject jitter (truth = mean over subjects)"
            if settings["jitter"]
            else "all with the same parameters"
        )
        lines += [
            f"A simulated study: {_count(settings['n_subjects'], 'synthetic subject')} × "
            f"{_count(len(result['data']['per_task']), 'task')} × "
            f"{_count(settings['n_trials'], 'trial')} "
            f"(seed {settings['seed']}), {jitter}: the thesis's Figure 4.4 rewards and "
            f"discounts, confidences η = "
            + ", ".join(
                f"{DEFAULT_ETA[t]:g} (task {t})" for t in sorted(result["data"]["per_task"])
            )
            + ".",
            f"Written to `{_rel(result['data']['paths']['vr_walking'], out)}/` and "
            f"`{_rel(Path(result['data']['paths']['samples']).parent, out)}/` "
            f"(with `{_rel(result['data']['paths']['truth'], out)}`), read back with "
            f"`read_trials` from `{_rel(result['data']['read_from'], out)}`: "
            f"{result['data']['read_report']}.",
        ]
        rt = result["data"]["roundtrip"]
        lines.append(
            f"Round trip: the vr-walking copy reads back as {rt['n_vr_walking']} trials "
            f"({rt['unmatched']} unmatched), positions within "
            f"{rt['max_position_difference_m'] * 1000:.1f} mm of the table's (the format "
            f"rounds to 1 mm), the same removals in {rt['same_removals']} of {rt['n_table']}."
        )
    else:
        lines += [f"Data: `{result['data']['read_from']}`: {result['data']['read_report']}."]
    return lines


def _recovery_section(result: dict, fits: dict[int, TaskFit]) -> list[str]:
    """The mode, the data counts, the recovered parameters and eta against the reference."""
    settings = result["settings"]
    label = result["reference"]["label"]
    reference = {int(k): v for k, v in result["reference"]["per_task"].items()}
    lines = [
        "",
        f"Mode: {'quick' if settings['quick'] else 'default'}; optimizer {settings['method']}"
        f"; wall time {result['wall_time_s']:.1f} s ("
        + ", ".join(f"{k} {v:.1f} s" for k, v in result["timings_s"].items() if k != "total")
        + ").",
        "",
        "## Data",
        "",
        data_table({int(k): v for k, v in result["data"]["per_task"].items()}),
        "",
        "## Recovered parameters",
        "",
        "Pooled fit per task (all subjects' decisions), modules [target, obstacle, path]; "
        "rewards normalised so that their absolute values sum to 1 (thesis eq. 2.5, "
        "Figure 4.4); η estimated with them (policy softmax(η Q)); discounts bounded to "
        "[0.1, 0.9] as in the thesis.",
        "",
        recovery_table(result["recovery"]["rows"], label),
        "",
        "† the " + label + " reward is about 0 (|r| < "
        f"{IDENTIFIABLE_REWARD}): the discount has almost no effect on the policy and is not "
        "identifiable. ‡ the discount ended on a bound (its uncertainty is one-sided).",
        "",
    ]
    summary = result["recovery"]["summary"]
    if summary["max_abs_reward_error"] is not None:
        word = "Recovery error" if label == "true" else "Difference from the thesis"
        lines += [
            f"{word}: rewards max {fmt(summary['max_abs_reward_error'], 3)}, mean "
            f"{fmt(summary['mean_abs_reward_error'], 3)}; discounts of identifiable modules "
            f"max {fmt(summary['max_abs_discount_error_identifiable'], 3)}, mean "
            f"{fmt(summary['mean_abs_discount_error_identifiable'], 3)}.",
            "",
        ]
    lines += [eta_table(fits, reference, label), ""]
    if label == "thesis":
        lines += [
            "(The thesis reports no η: its likelihoods appear to use the normalised "
            'rewards with η = 1, the "LL thesis" column.)',
            "",
        ]
    return lines


def _agents_section(result: dict) -> list[str]:
    """Thesis Table 4.2: the agents on the decisions."""
    lines: list[str] = []
    folds = result["evaluation"]["folds"]
    cv = (
        "cross-validated over trials with "
        + ", ".join(f"{n} folds (task {t})" for t, n in folds.items())
        if any(folds.values())
        else "in sample only (no cross-validation)"
    )
    lines += [
        "## Agents: modular vs Reflex vs Random (thesis Table 4.2)",
        "",
        "Angular difference (degrees) between the action the agent chooses and the human's "
        + ("(here: the simulated subjects') " if result["simulated"] else "")
        + "action, and log likelihood of those actions under the "
        "agent's policy: *LL* with each agent's fitted confidence, *LL thesis* with the "
        "normalised rewards (modular) or unit-scale scores (Reflex) at η = 1, the thesis's "
        f"apparent convention. {cv.capitalize()}.",
        "",
        result["evaluation"]["table"],
        "",
    ]
    return lines


def _figures_section(result: dict, out: Path) -> list[str]:
    """The figures, each with its caption."""
    lines: list[str] = []
    figs = result["figures"]
    for name, title in (
        ("figure-4.4", "Figure 4.4: trajectories"),
        ("figure-4.5", "Figure 4.5: targets and obstacles hit"),
    ):
        fig = figs.get(name, {})
        png = next((f for f in fig.get("files", []) if str(f).endswith(".png")), None)
        lines += [f"## {title}", ""]
        if png:
            lines += [f"![{title}]({_rel(png, out)})", ""]
        if name == "figure-4.4":
            lines += [
                "Black: the subjects' trajectories on the scene most subjects walked; "
                "green: the modular agent with the recovered parameters walking from the "
                "same starts (softmax policy, fitted η). Captions: recovered and thesis "
                "rewards and discounts.",
                "",
            ]
        if name == "figure-4.5" and fig.get("table"):
            lines += [
                "Per trial, mean and 95% percentile-bootstrap interval over trials; the "
                "agents walk every human trial's scene from the human's start.",
                "",
                fig["table"],
                "",
            ]
    for name in OTHER_FIGURES:
        fig = figs.get(name)
        if fig is None:
            continue
        title = name.replace("figure-", "Figure ")
        if fig["status"] == "ok":
            png = next((f for f in fig["files"] if str(f).endswith(".png")), None)
            lines += [f"## {title}", ""]
            if png:
                lines += [f"![{title}]({_rel(png, out)})", ""]
        elif fig["status"] in ("failed", "skipped"):
            lines += [f"## {title}", "", f"Not drawn: {fig['error']}", ""]
    return lines


def _files_section(result: dict, out: Path) -> list[str]:
    """Every file the demo wrote."""
    lines: list[str] = []
    lines += ["## Files", "", "- `demo.json`: every number of this report."]
    for fig in result["figures"].values():
        for f in fig.get("files", []):
            lines.append(f"- `{_rel(f, out)}`")
    return lines


def report_markdown(result: dict, fits: dict[int, TaskFit], out: Path) -> str:
    """The Markdown report of a demo run (``result`` as :func:`run` builds it)."""
    lines = ["# pmirl demo", ""]
    lines += _data_section(result, out)
    lines += _recovery_section(result, fits)
    lines += _agents_section(result)
    lines += _figures_section(result, out)
    lines += demo_lines(result.get("hierarchical"), lambda path: _rel(path, out))
    lines += _files_section(result, out)
    return "\n".join(lines) + "\n"
