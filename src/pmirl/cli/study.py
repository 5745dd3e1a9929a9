"""The study commands: ``pmirl fit``, ``evaluate``, ``simulate`` and ``demo``.

``fit`` and ``evaluate`` write three files next to each other: ``NAME.json`` (every number and
setting, with the cut-offs and the read report), ``NAME.csv`` (tidy rows: :mod:`pmirl.cli.tables`)
and ``NAME.png`` (a forest plot of the parameters, or the agents compared:
:mod:`pmirl.plots`). All outputs are checked before the data are read (one overwrite policy:
refuse unless ``--force``) and written atomically.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from pmirl.cli._common import (
    CUTOFFS,
    DASK,
    READING,
    RUN,
    By,
    Cluster,
    Force,
    Grouping,
    Intervals,
    Method,
    Optimizer,
    Out,
    Quiet,
    Reading,
    Run,
    Seed,
    Tasks,
    _done,
    _json,
    check_file_outputs,
    check_output,
    console,
    with_options,
)
from pmirl.cli.tables import evaluate_rows, fit_rows, forest_label

OutFile = Annotated[Path, typer.Option("--out", help="Output JSON file (.csv and .png beside it).")]
DataArg = Annotated[Path, typer.Argument(help="Data folder or file.")]


def register(app: typer.Typer) -> None:
    """Add the study commands to ``app``."""
    app.command("fit")(fit_command)
    app.command("evaluate")(evaluate_command)
    app.command("simulate")(simulate_command)
    app.command("demo")(demo)


def _record_read(study: dict, data: Path, report) -> None:
    """Write the data folder, the cut-offs and the read report into a result (every result
    says what it used; ``pmirl report`` finds the data through ``data``)."""
    study["data"] = str(Path(data).resolve())
    study["settings"]["cutoffs"] = report.to_dict()["cutoffs"]
    study["read_report"] = report.to_dict()


def _write_outputs(paths: list[Path], study: dict, rows: list[dict], figure) -> None:
    from pmirl.plots import save_figure
    from pmirl.report import write_csv

    json_path, csv_path, png_path = paths
    _json(json_path, study)
    write_csv(csv_path, rows)
    save_figure(figure, png_path)
    for path in paths:
        console.print("[green]wrote[/green]", escape(str(path)), highlight=False, soft_wrap=True)


def _warn_not_identified(fits: list[dict]) -> None:
    for f in fits:
        missing = f.get("not_identified") or []
        if missing:
            key = ", ".join(f"{k} {f[k]}" for k in ("task", "subject", "trial") if k in f)
            console.print(
                "[yellow]warning:[/yellow]",
                escape(
                    f"{key}: module(s) {', '.join(missing)} have no object in any decision: "
                    "not identified, held out of the fit (reported as n/a)"
                ),
                highlight=False,
                soft_wrap=True,
            )


@with_options(READING, RUN, DASK)
def fit_command(
    data: DataArg,
    out: OutFile = Path("fit.json"),
    task: Tasks = None,
    by: By = Grouping.pooled,
    method: Method = Optimizer.cmaes,
    l1: Annotated[float, typer.Option(min=0.0, help="L1 weight on the rewards (eq. 2.7).")] = 0.0,
    radius: Annotated[bool, typer.Option(help="Fit a radius per module.")] = False,
    fixed_eta: Annotated[bool, typer.Option(help="Fix eta at 1 (the thesis).")] = False,
    intervals: Intervals = None,
    *,
    reading: Reading,
    run: Run,
    cluster: Cluster,
) -> None:
    """Fit the modular navigation model (target, obstacle, path) to walking data."""
    from pmirl.navigation.fit import FitSettings, fit_study, navigation_model
    from pmirl.plots import forest_plot

    paths = check_file_outputs(out, (".csv", ".png"), run.force)
    settings = FitSettings(
        method=str(method),
        l1=l1,
        random_state=run.seed,
        intervals=None if intervals is None else str(intervals),
    )
    model = navigation_model(estimate_eta=not fixed_eta, radius=radius)
    trials, report = reading.read(data, task, run.quiet)
    with cluster.context():
        study = fit_study(
            trials, by=str(by), model=model, settings=settings, progress=not run.quiet
        )
    _record_read(study, data, report)
    _warn_not_identified(study["fits"])
    print(study["table"])
    rows = fit_rows(study)
    shown = [r for r in rows if not r["parameter"].endswith(".reward")]  # scaled: CSV only
    figure = forest_plot(
        shown, label=forest_label, color="task", title=f"pmirl fit ({by}, {method})"
    )
    _write_outputs(paths, study, rows, figure)


@with_options(READING, RUN, DASK)
def evaluate_command(
    data: DataArg,
    out: OutFile = Path("evaluate.json"),
    task: Tasks = None,
    folds: Annotated[int, typer.Option(min=0, help="Cross-validation folds over trials.")] = 5,
    importance: Annotated[bool, typer.Option(help="Module importance (refits).")] = True,
    method: Method = Optimizer.cmaes,
    *,
    reading: Reading,
    run: Run,
    cluster: Cluster,
) -> None:
    """Modular vs Reflex vs Random: angular difference and log likelihood, in-sample and CV."""
    from pmirl.navigation.evaluate import EvalSettings, evaluate_study
    from pmirl.plots import agent_comparison

    paths = check_file_outputs(out, (".csv", ".png"), run.force)
    settings = EvalSettings(folds=folds, seed=run.seed, importance=importance, method=str(method))
    trials, report = reading.read(data, task, run.quiet)
    with cluster.context():
        study = evaluate_study(trials, task=task, settings=settings, progress=not run.quiet)
    _record_read(study, data, report)
    print(study["table"])
    rows = evaluate_rows(study)
    metrics = [
        ("angular_difference_deg", "angular difference (deg)"),
        ("log_likelihood_per_decision", "log likelihood / decision"),
    ]
    figure = agent_comparison(rows, metrics, title="pmirl evaluate: agents compared")
    _write_outputs(paths, study, rows, figure)


def simulate_command(
    out: Out = Path("synthetic"),
    task: Annotated[list[int] | None, typer.Option("--task", help="Task(s), default all.")] = None,
    subjects: Annotated[int, typer.Option("--subjects", min=1, help="Synthetic subjects.")] = 4,
    trials: Annotated[
        int, typer.Option("--trials", min=1, help="Trials per subject and task.")
    ] = 8,
    seed: Seed = 0,
    quiet: Quiet = False,
    force: Force = False,
) -> None:
    """Synthetic subjects with known parameters walking generated scenes (both formats).

    With ``--force`` into a used folder, its ``vr-walking`` and ``table`` folders are replaced
    (old trial files would otherwise be read together with the new ones).
    """
    from pmirl.navigation.simulate import simulate_to_folder

    check_output(out, "dir", force)
    bad = [t for t in task or [] if t not in (1, 2, 3, 4)]
    if bad:
        raise typer.BadParameter(f"tasks must be 1 to 4, got {bad}", param_hint="--task")
    for sub in ("vr-walking", "table"):
        if (out / sub).is_dir():
            shutil.rmtree(out / sub)
    paths = simulate_to_folder(task or [1, 2, 3, 4], subjects, trials, seed, out)
    if not quiet:
        for name, path in paths.items():
            console.print(f"{name}: {path}", markup=False, highlight=False, soft_wrap=True)


@with_options(CUTOFFS, RUN, DASK)
def demo(
    out: Out = Path("pmirl-demo"),
    data: Annotated[Path | None, typer.Option(help="Real data folder (vr-walking layout).")] = None,
    quick: Annotated[bool, typer.Option(help="A smaller run, for a smoke test.")] = False,
    *,
    cutoffs: tuple[int, int],
    run: Run,
    cluster: Cluster,
) -> None:
    """The main job: simulate a small study (or read --data), fit, evaluate, draw, report.

    The cut-offs apply to --data; the demo's own simulated study is read whole.
    """
    check_output(out, "dir", run.force)
    from pmirl._affinity import start_jax_on_one_thread
    from pmirl.experiments import demo as demo_module
    from pmirl.fitting.pool import usable_cores

    if usable_cores() <= demo_module.LANES:  # the lanes keep the cores busy: XLA's own
        start_jax_on_one_thread()  # threads would only wait for each other

    config = demo_module.Config(
        data=data, quick=quick, seed=run.seed, drop_first=cutoffs[0], drop_last=cutoffs[1]
    )
    with cluster.context():
        summary = demo_module.run(config, out, progress=not run.quiet)
    _done(summary, out)
