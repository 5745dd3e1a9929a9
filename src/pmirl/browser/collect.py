"""Gather everything the study browser shows from an output folder (one JSON-ready dict).

:func:`collect` reads the results in the folder (:func:`pmirl.browser.sources.find_results`),
the data they were computed from (recorded in the results, or given), and builds

- ``trials``: per trial the scene, the human trajectory, the decisions with the fitted
  model's action probabilities and module Q values (:mod:`pmirl.browser.predict`), and the
  modular agent's and Reflex's walks from the same start (:mod:`pmirl.browser.walks`; walks
  stored in the folder, Figure 4.5's, are shown instead of walked again);
- ``parameters``, ``comparison``, ``importance``: the study views (:mod:`pmirl.browser.tables`);
- ``figures``: the PNGs in the folder, base64-encoded.

The model of a trial is the most pooled fit of its task among the results on the same data
(pooled over subjects, as the thesis, else the subject's fit, else the trial's), preferring
``demo`` over ``table-4.2`` over ``evaluate`` over ``fit`` results.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pmirl.browser import tables
from pmirl.browser.predict import trial_predictions
from pmirl.browser.settings import model_from_settings, navigation_config, theta_of
from pmirl.browser.sources import ResultFile, find_results, output_files, resolve_data
from pmirl.browser.walks import trial_walks
from pmirl.data.io import read_trials
from pmirl.data.trial import Trial
from pmirl.fitting.pool import thread_map
from pmirl.model import ModularModel
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.walk_store import load_walks
from pmirl.report import spawn_seeds

FIGURE_BUDGET_BYTES = 6_000_000
"""PNGs are embedded until their total reaches this (the page stays under 10 MB)."""
WALK_BATCH = 512
"""Trials whose agents walk in lockstep at a time (bounds memory: a row of path-grid arrays
per walk; keeps the progress bar moving). The walks do not depend on it."""


@dataclass
class Fitted:
    """One fit, ready to predict: where it came from, its key, model, settings and theta."""

    result: ResultFile
    fit: dict
    model: ModularModel
    config: NavigationConfig
    theta: np.ndarray

    @property
    def level(self) -> int:
        """0 pooled, 1 per subject, 2 per trial."""
        return int("subject" in self.fit) + int("trial" in self.fit)

    def covers(self, trial: Trial) -> bool:
        return (
            int(self.fit["task"]) == trial.task
            and str(self.fit.get("subject", trial.subject)) == trial.subject
            and int(self.fit.get("trial", trial.trial)) == trial.trial
        )

    def label(self) -> str:
        key = ", ".join(f"{k} {v}" for k, v in tables.fit_key(self.fit).items())
        return f"{self.result.label}: {key}"


def _r(values, digits: int):
    """Rounded nested lists (JSON: small and exact enough for the page)."""
    return np.round(np.asarray(values, dtype=np.float64), digits).tolist()


def choose_data(
    results: list[ResultFile], folder: Path, data: Path | None
) -> tuple[Path, list[ResultFile]]:
    """The data set of the trial browser and the results computed on it.

    ``data`` (``pmirl report --data``) wins; otherwise the first result's recorded data.
    Results that record no data are taken to be on the chosen data.

    Raises:
        ValueError: no data given and none recorded (naming the files that lack it).
    """
    recorded = {id(r): resolve_data(r, folder) for r in results}
    if data is None:
        data = next((p for p in recorded.values() if p is not None), None)
        if data is None:
            names = ", ".join(r.label for r in results) or "(no results)"
            raise ValueError(
                f"{folder}: the results ({names}) do not record where their data is; "
                "give it with --data DATA"
            )
    data = Path(data)
    if not data.exists():
        raise ValueError(f"{data}: no such data file or folder")
    same = [
        r for r in results if recorded[id(r)] is None or recorded[id(r)].resolve() == data.resolve()
    ]
    return data, same


def fitted_models(results: list[ResultFile]) -> list[Fitted]:
    """Every fit of ``results`` as :class:`Fitted`, in preference order (module docstring)."""
    out = []
    for result in results:
        model = model_from_settings(result.model)
        config = navigation_config(result.navigation)
        for fit in result.fits:
            theta = theta_of(model, fit["summary"], f"{result.label} task {fit['task']}")
            out.append(Fitted(result, fit, model, config, theta))
    return sorted(out, key=lambda f: f.level)


def _group(trials: list[Trial], fitted: Fitted) -> list[Trial]:
    return [t for t in trials if fitted.covers(t)]


def fit_intervals(fitted: Fitted, trials: list[Trial], notes: list[str]) -> dict | None:
    """The computed intervals of one fit (:func:`pmirl.browser.tables.wald_intervals`) from
    its decisions in ``trials``; None, with a note, where those are not the fit's decisions."""
    group = _group(trials, fitted)
    if not group:
        notes.append(f"{fitted.label()}: no trials of this fit in the data; no intervals")
        return None
    data, _ = decisions(group, fitted.config)
    summary = fitted.fit["summary"]
    expected = summary.get("n_decisions")
    if expected is not None and len(data) != expected:
        notes.append(
            f"{fitted.label()}: the data give {len(data)} decisions, the fit had {expected} "
            "(other cut-offs or data?); no intervals, and its predictions may differ"
        )
        return None
    return tables.wald_intervals(
        fitted.model, fitted.theta, data.demos, summary.get("at_bounds", [])
    )


def parameter_rows(
    results: list[ResultFile], fits: list[Fitted], trials, intervals: bool, notes: list[str]
) -> list[dict]:
    """The parameter table: every fit of every result, with intervals (if ``intervals``)
    where the fit's decisions are at hand (:func:`fit_intervals`)."""
    rows = []
    by_id = {id(f.fit): f for f in fits}
    for result in results:
        for fit in result.fits:
            fitted = by_id.get(id(fit))
            found = fit_intervals(fitted, trials, notes) if intervals and fitted else None
            rows.append(tables.parameter_row(result, fit, found))
    return rows


def _walk_points(positions: np.ndarray) -> list:
    return _r(positions, 3)


def trial_entry(trial: Trial, fitted: Fitted | None) -> dict:
    """Everything the trial browser draws for one trial (module docstring) but the agents'
    walks (:func:`add_walks`; ``modular`` and ``reflex`` stay None without them)."""
    entry = {
        "id": f"{trial.subject}/{trial.task}/{trial.trial}",
        "subject": trial.subject,
        "task": trial.task,
        "trial": trial.trial,
        "source": trial.source,
        "targets": _r(trial.targets, 3),
        "target_removed_at": trial.target_removed_at.tolist(),
        "obstacles": _r(trial.obstacles, 3),
        "obstacle_removed_at": trial.obstacle_removed_at.tolist(),
        "path": _r(trial.path, 3),
        "end": None if trial.end is None else _r(trial.end, 3),
        "human": _r(trial.position, 3),
        "fit": None,
        "decisions": None,
        "modular": None,
        "reflex": None,
    }
    if fitted is None:
        return entry
    pred = trial_predictions(trial, fitted.config, fitted.model, fitted.theta)
    entry["fit"] = fitted.label()
    entry["modules"] = list(fitted.model.module_names)
    entry["eta"] = round(pred["eta"], 4)
    entry["decisions"] = {
        "sample": pred["sample"].tolist(),
        "human": pred["human"].tolist(),
        "turn": _r(pred["turn"], 1),
        "heading": _r(pred["heading"], 1),
        "p": _r(pred["p"], 4),
        "q": _r(pred["q"], 4),
    }
    return entry


def add_walks(entry: dict, walked: tuple[np.ndarray | None, np.ndarray]) -> dict:
    """Put the agents' walks (positions, :func:`pmirl.browser.walks.trial_walks`) into a
    trial's entry."""
    entry["reflex"] = _walk_points(walked[1])
    if walked[0] is not None:
        entry["modular"] = _walk_points(walked[0])
    return entry


def _call(job):
    return job()


def trial_entries(trials: list[Trial], covering: list, root: str, advance=None) -> list[dict]:
    """:func:`trial_entry` of every trial (without walks), sources relative to ``root`` (the
    data folder); ``advance()`` after each."""
    entries = []
    for trial, fitted in zip(trials, covering, strict=True):
        entry = trial_entry(trial, fitted)
        entry["source"] = entry["source"].replace(f"{root}/", "")  # shorter: in the data
        entries.append(entry)
        if advance is not None:
            advance()
    return entries


def stored_walks(folder: Path) -> tuple[dict, list[str], list[str]]:
    """The walks stored in ``folder`` (``*-walks.npz``, :mod:`pmirl.navigation.walk_store`;
    not under its data folders): ``(walks by key, the files read, notes on files that could
    not be read)``."""
    walks: dict = {}
    files, notes = [], []
    for path in output_files(folder, "*-walks.npz"):
        rel = path.relative_to(folder)
        try:
            walks.update(load_walks(path))
        except ValueError as error:
            notes.append(f"{rel.as_posix()}: stored walks not used ({error})")
            continue
        files.append(rel.as_posix())
    return walks, files, notes


def all_walks(
    trials: list[Trial], covering: list, seeds, stored: dict | None = None, advance=None
) -> tuple[list, int]:
    """:func:`pmirl.browser.walks.trial_walks` of every trial, :data:`WALK_BATCH` at a time
    (``stored``: walks not to walk again); ``advance(n)`` after each batch. Also the number of
    walks found in ``stored``."""
    out: list = []
    found = 0
    for start in range(0, len(trials), WALK_BATCH):
        batch = slice(start, start + WALK_BATCH)
        walked, n = trial_walks(trials[batch], covering[batch], seeds[batch], stored)
        out += walked
        found += n
        if advance is not None:
            advance(len(out) - start)
    return out, found


def page_walks(folder: Path, trials, covering, seeds, advance=None) -> tuple[list, list[str]]:
    """:func:`all_walks` with the walks stored in ``folder`` (:func:`stored_walks`), and the
    notes on where they came from."""
    stored, files, notes = stored_walks(folder)
    walked, found = all_walks(trials, covering, seeds, stored, advance)
    if files:
        total = sum(1 if f is None else 2 for f in covering)
        notes.append(
            f"agents' walks: {found} of {total} from {', '.join(files)} (the first walk "
            "of the same agent through the same scene), the others walked here"
        )
    return walked, notes


def figure_entries(folder: Path, budget: int = FIGURE_BUDGET_BYTES) -> tuple[list[dict], list]:
    """The PNG figures under ``folder`` (not under its data folders), base64, within
    ``budget`` bytes; and the notes on those left out."""
    out, notes, used = [], [], 0
    for path in output_files(folder, "*.png"):
        rel = path.relative_to(folder)
        size = path.stat().st_size
        if used + size > budget:
            notes.append(f"{rel.as_posix()}: not embedded ({size} bytes; figure budget {budget})")
            continue
        used += size
        out.append(
            {
                "name": rel.as_posix(),
                "png": base64.b64encode(path.read_bytes()).decode("ascii"),
            }
        )
    return out, notes


def _cutoffs(results: list[ResultFile], drop_first, drop_last) -> tuple:
    """The cut-offs to read the data with: those given, else those the first of ``results``
    that records them read it with (a demo of simulated data reads it uncut), else None (the
    reader's default)."""
    if drop_first is not None or drop_last is not None:
        return drop_first, drop_last
    recorded = next((r.cutoffs for r in results if r.cutoffs is not None), None)
    return recorded if recorded is not None else (None, None)


def _results(folder: Path) -> tuple[list[ResultFile], list[str]]:
    """:func:`find_results` of ``folder``; a ValueError when there are none."""
    results, skipped = find_results(folder)
    if not results:
        raise ValueError(
            f"{folder}: no results of pmirl demo, fit, evaluate or reproduce table-4.2 found"
        )
    return results, skipped


def _read_data(results: list[ResultFile], folder: Path, data, cutoffs: tuple, given) -> tuple:
    """``(data path, the results on those data, the trials sorted, the read report's
    summary)``: :func:`choose_data`, read with the cut-offs of :func:`_cutoffs` (unless
    ``given``, the pair, holds trials)."""
    data_path, same = choose_data(results, folder, None if data is None else Path(data))
    if given[0] is None:
        drop_first, drop_last = _cutoffs(same, *cutoffs)
        trials, report = read_trials(data_path, drop_first=drop_first, drop_last=drop_last)
        given = (trials, report.summary())
    trials = sorted(given[0], key=lambda t: (_natural(t.subject), t.task, t.trial))
    return data_path, same, trials, given[1]


def _natural(subject: str) -> tuple:
    return (0, int(subject), "") if subject.isdigit() else (1, 0, subject)


def collect(
    folder: str | Path,
    data: str | Path | None = None,
    seed: int = 0,
    walks: bool = True,
    intervals: bool = True,
    advance=None,
    drop_first: int | None = None,
    drop_last: int | None = None,
    trials: list[Trial] | None = None,
    read_report: str | None = None,
) -> dict:
    """Everything the page shows (module docstring), JSON-ready.

    Args:
        folder: the output folder of ``pmirl demo``, ``fit``, ``evaluate`` or ``reproduce``.
        data: the data the results were computed from, where they do not record it.
        seed: seed of the modular agent's walks (one derived seed per trial).
        walks: compute the agents' walks.
        intervals: compute the parameters' intervals (:func:`fit_intervals`; JAX compiles
            the Hessian of each data size).
        advance: progress callback, called once per trial's predictions and with the count
            of each batch of trials walked (``set_total`` first when it has one). The walks
            run in a thread beside the rest (``PMIRL_THREADS=1``: one after the other).
        drop_first, drop_last: samples cut at the start / end of each trial when reading the
            data (both ``None``: those the results record, :func:`_cutoffs`, else the readers'
            default, the thesis's 5 and 15).
        trials, read_report: the data's trials as read so (and the read report's summary),
            where the caller has them (the demo): not read again.

    Raises:
        ValueError: no results in ``folder``, or no data (see :func:`choose_data`).
    """
    folder = Path(folder)
    results, skipped = _results(folder)
    cutoffs, given = (drop_first, drop_last), (trials, read_report)
    data_path, same, trials, report = _read_data(results, folder, data, cutoffs, given)
    root = (data_path if data_path.is_dir() else data_path.parent).as_posix()
    fits = fitted_models(same)
    if advance is not None and hasattr(advance, "set_total"):
        advance.set_total(len(trials) * (2 if walks else 1))
    seeds = spawn_seeds(seed, len(trials))
    covering = [next((f for f in fits if f.covers(trial)), None) for trial in trials]
    notes = list(skipped) + [
        f"{r.label}: computed on other data; shown in the study views only"
        for r in results
        if r not in same
    ]

    def views() -> tuple:
        entries = trial_entries(trials, covering, root, advance)
        parameters = parameter_rows(results, fits, trials, intervals, notes)
        return entries, parameters, figure_entries(folder)

    def walk() -> tuple[list, list[str]] | None:
        return page_walks(folder, trials, covering, seeds, advance) if walks else None

    # the walks (large NumPy steps, mostly without Python's lock) beside the rest
    walking, (entries, parameters, (figures, figure_notes)) = thread_map(_call, [walk, views])
    for entry, pair in zip(entries, walking[0] if walking else (), strict=False):
        add_walks(entry, pair)
    notes += (walking[1] if walking else []) + figure_notes
    first = fits[0].config if fits else NavigationConfig()
    return {
        "title": f"pmirl study: {folder.resolve().name}",
        "folder": str(folder),
        "data": str(data_path),
        "read_report": report,
        "sources": [{"label": r.label, "kind": r.kind} for r in results],
        "notes": notes,
        "angles_deg": first.actions.angles_deg.tolist(),
        "subjects": sorted({t.subject for t in trials}, key=_natural),
        "tasks": sorted({t.task for t in trials}),
        "trials": entries,
        "parameters": parameters,
        "comparison": [row for r in results for row in tables.comparison_rows(r)],
        "importance": [row for r in results for row in tables.importance_rows(r)],
        "figures": figures,
        "interval_level": tables.LEVEL if intervals else None,
    }
