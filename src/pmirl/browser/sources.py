"""The results in an output folder: which command wrote each JSON file, and what it holds.

``pmirl report DIR`` reads every ``*.json`` under ``DIR`` and recognises, by content, the
results of

- ``pmirl demo`` (``demo.json``: ``"experiment": "demo"``);
- ``pmirl reproduce table-4.2`` (``table-4.2.json``: ``config``, ``study`` and ``rows``);
- ``pmirl evaluate`` (an :func:`pmirl.navigation.evaluate.evaluate_study` result: ``tasks`` and
  ``settings.n_folds``);
- ``pmirl fit`` (a :func:`pmirl.navigation.fit.fit_study` result: ``fits`` and ``settings.by``).

Each becomes a :class:`ResultFile` with the same fields whatever wrote it: the fits (one per
task, subject or trial), the agents' Table 4.2 metrics, module importance, where the data
came from (when the file records it) and the decision and model settings.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

KINDS = ("demo", "table-4.2", "evaluate", "fit")
"""Result kinds, in the order their fits are preferred for the trial browser."""

SKIP_FOLDERS = ("data",)
"""Sub-folders of an output folder not searched for results (a simulated study's data)."""


@dataclass
class ResultFile:
    """One recognised result file, in a common form.

    Attributes:
        path: the file.
        label: its path relative to the output folder (shown on the page).
        kind: one of :data:`KINDS`.
        data: the data folder or file it was computed from, if recorded.
        cutoffs: the ``(drop_first, drop_last)`` it read the data with, if recorded (an entry
            None: the reader's default).
        subjects / tasks: the subjects and tasks it was restricted to (None: all).
        navigation: the :class:`pmirl.navigation.decisions.NavigationConfig` as a dict, if
            recorded (None: the defaults).
        model: the model settings (:func:`pmirl.navigation.fit.model_dict`), if recorded.
        fits: one entry per fit: ``task`` and, per subject or trial, ``subject`` / ``trial``,
            plus ``summary`` (:func:`pmirl.navigation.fit.fit_summary`).
        agents: task -> agent -> ``{"in_sample": metrics, "cv": metrics}``.
        importance: task -> module -> ``{"loss", "loss_per_decision", ...}``.
        thesis: the thesis's published Table 4.2 numbers, where the file carries them.
    """

    path: Path
    label: str
    kind: str
    data: Path | None = None
    cutoffs: tuple[int | None, int | None] | None = None
    subjects: tuple[str, ...] | None = None
    tasks: tuple[int, ...] | None = None
    navigation: dict | None = None
    model: dict | None = None
    fits: list[dict] = field(default_factory=list)
    agents: dict[str, dict] = field(default_factory=dict)
    importance: dict[str, dict] = field(default_factory=dict)
    thesis: dict | None = None


def classify(content: dict) -> str | None:
    """The kind (:data:`KINDS`) of a parsed result file, or None for anything else."""
    if not isinstance(content, dict):
        return None
    settings = content.get("settings")
    if content.get("experiment") == "demo":
        return "demo"
    if {"config", "study", "rows"} <= content.keys():
        return "table-4.2"
    if isinstance(settings, dict) and "tasks" in content and "n_folds" in settings:
        return "evaluate"
    if isinstance(settings, dict) and isinstance(content.get("fits"), list) and "by" in settings:
        return "fit"
    return None


def _tuple(values, kind):
    return None if values is None else tuple(kind(v) for v in values)


def _task_results(tasks: dict) -> tuple[list[dict], dict, dict]:
    """Fits, agents and importance of an ``evaluate_study``-like ``tasks`` mapping."""
    fits, agents, importance = [], {}, {}
    for task, result in tasks.items():
        if "fit" in result:
            fits.append({"task": int(task), "summary": result["fit"]})
        if "agents" in result:
            agents[str(task)] = result["agents"]
        if "importance" in result:
            importance[str(task)] = result["importance"]
    return fits, agents, importance


def _from_evaluation(path, label, kind, study: dict, **fields) -> ResultFile:
    fits, agents, importance = _task_results(study.get("tasks", {}))
    settings = study.get("settings", {})
    return ResultFile(
        path,
        label,
        kind,
        navigation=fields.pop("navigation", settings.get("navigation")),
        model=fields.pop("model", settings.get("model")),
        fits=fits,
        agents=agents,
        importance=importance,
        **fields,
    )


def parse_result(path: Path, label: str, content: dict, kind: str) -> ResultFile:
    """A :class:`ResultFile` from a parsed file of a known ``kind``."""
    if kind == "demo":
        data = content.get("data", {}).get("read_from")
        cutoffs = content.get("data", {}).get("cutoffs")
        settings = content.get("settings", {})
        return _from_evaluation(
            path,
            label,
            kind,
            content.get("evaluation", {}),
            data=Path(data) if data else None,
            cutoffs=tuple(cutoffs) if cutoffs else None,
            subjects=_tuple(settings.get("subjects"), str),
            tasks=_tuple(settings.get("tasks"), int),
            navigation=settings.get("navigation"),
            model=settings.get("model"),
        )
    if kind == "table-4.2":
        config = content["config"]
        return _from_evaluation(
            path,
            label,
            kind,
            content["study"],
            data=Path(config["data"]) if config.get("data") else None,
            subjects=_tuple(config.get("subjects"), str),
            tasks=_tuple(config.get("tasks"), int),
            thesis=content.get("thesis", {}).get("table_4_2"),
        )
    if kind == "evaluate":
        data = content.get("data")
        return _from_evaluation(path, label, kind, content, data=Path(data) if data else None)
    settings = content["settings"]
    fits = [
        {
            **{k: f[k] for k in ("task", "subject", "trial") if k in f},
            "summary": f,
        }
        for f in content["fits"]
    ]
    data = content.get("data")
    return ResultFile(
        path,
        label,
        kind,
        data=Path(data) if data else None,
        navigation=settings.get("navigation"),
        model=settings.get("model"),
        fits=fits,
    )


def output_files(folder: Path, pattern: str) -> list[Path]:
    """The files of ``folder`` matching ``pattern`` (any depth, sorted), but for those under
    its data folders (:data:`SKIP_FOLDERS`): the results, figures and stored walks."""
    out = []
    for path in sorted(folder.rglob(pattern)):
        parts = path.relative_to(folder).parts
        if parts and parts[0] in SKIP_FOLDERS and len(parts) > 1:
            continue
        out.append(path)
    return out


def find_results(folder: str | Path) -> tuple[list[ResultFile], list[str]]:
    """Every recognised result under ``folder``, in :data:`KINDS` order, and the JSON files
    that were not recognised (``"name: reason"``, listed on the page).

    Raises:
        ValueError: ``folder`` is not a folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder (give the output folder of a pmirl command)")
    found, skipped = [], []
    for path in output_files(folder, "*.json"):
        label = path.relative_to(folder).as_posix()
        try:
            content = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            skipped.append(f"{label}: not readable JSON ({err})")
            continue
        kind = classify(content)
        if kind is None:
            skipped.append(f"{label}: not a demo, table-4.2, evaluate or fit result")
            continue
        found.append(parse_result(path, label, content, kind))
    found.sort(key=lambda r: (KINDS.index(r.kind), r.label))
    return found, skipped


def resolve_data(result: ResultFile, folder: Path) -> Path | None:
    """The recorded data path of ``result`` if it exists: as recorded, or relative to the
    result's own folder or to ``folder`` (an output folder moved with its ``data/``)."""
    if result.data is None:
        return None
    candidates = [result.data]
    if not result.data.is_absolute():
        candidates += [result.path.parent / result.data, folder / result.data]
    else:
        parts = result.data.parts
        if "data" in parts:  # e.g. /old/place/out/data/table -> folder/data/table
            candidates.append(folder.joinpath(*parts[parts.index("data") :]))
    for path in candidates:
        if path.exists():
            return path
    return None
