"""The ``pmirl`` command: a thin layer over the library (each command calls one function).

Commands:
    pmirl demo                      the main job on built-in (simulated) data, or --data DIR
    pmirl reproduce NAME --out DIR  one thesis table or figure (see ``pmirl reproduce --help``)
    pmirl fit DATA --out FILE.json  fit the navigation model to any data set
    pmirl evaluate DATA --out FILE.json   modular vs Reflex vs Random on any data set
    pmirl simulate --out DIR        synthetic subjects with known parameters
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

app = typer.Typer(
    help="Parameterized modular inverse reinforcement learning (Zhang 2015).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
reproduce = typer.Typer(help="Reproduce a table or figure of the thesis.", no_args_is_help=True)
app.add_typer(reproduce, name="reproduce")
console = Console(stderr=True)

Out = Annotated[Path, typer.Option("--out", help="Output folder.")]
Seed = Annotated[int, typer.Option("--seed", help="Master random seed.")]
Quiet = Annotated[bool, typer.Option("--quiet", help="No progress bars.")]


@contextmanager
def _user_errors():
    """Bad input (a missing folder, a malformed file) ends with its message, not a traceback."""
    try:
        yield
    except (ValueError, FileNotFoundError, NotADirectoryError) as err:
        console.print(f"[red]error:[/red] {err}")
        raise typer.Exit(2) from err


def _done(summary: dict | None, out: Path) -> None:
    console.print(f"[green]wrote[/green] {out}")
    files = (summary or {}).get("files") or []
    for f in files.values() if isinstance(files, dict) else files:
        console.print(f"  {f}")


def _parse_floats(text: str, n: int | None, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as err:
        raise typer.BadParameter(
            f"{what}: '{text}' is not a comma-separated list of numbers"
        ) from err
    if n is not None and len(values) != n:
        raise typer.BadParameter(f"{what}: expected {n} numbers, got {len(values)} in '{text}'")
    return values


@reproduce.command("table-4.1")
def reproduce_table_4_1(
    out: Out = Path("results/table-4.1"),
    objects: Annotated[
        str, typer.Option(help="Module objects: 'nearest' (thesis) or 'sum'.")
    ] = "nearest",
    layouts: Annotated[int, typer.Option(help="Random layouts per task.")] = 10,
    method: Annotated[str, typer.Option(help="'cmaes' (thesis) or 'lbfgs'.")] = "cmaes",
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Thesis Table 4.1: recover (r1, r2, gamma1, gamma2) on a 20 x 20 gridworld."""
    from pmirl.experiments import table_4_1

    config = table_4_1.Config(objects=objects, n_layouts=layouts, method=method, seed=seed)
    _done(table_4_1.run(config, out, progress=not quiet), out)


@reproduce.command("figure-4.1")
def reproduce_figure_4_1(
    out: Out = Path("results/figure-4.1"),
    params: Annotated[
        list[str] | None,
        typer.Option("--params", help="A parameter set 'r1,r2,gamma1,gamma2' (repeatable)."),
    ] = None,
    size: Annotated[int, typer.Option(help="Grid side.")] = 20,
    quiet: Quiet = False,
) -> None:
    """Thesis Figure 4.1: heatmaps of the modular value function, one object per module."""
    from pmirl.experiments import figure_4_1

    kwargs = {"size": size}
    if params:
        kwargs["param_sets"] = tuple(_parse_floats(p, 4, "--params") for p in params)
    config = figure_4_1.Config(**kwargs)
    _done(figure_4_1.run(config, out, progress=not quiet), out)


@reproduce.command("figure-4.2")
def reproduce_figure_4_2(
    out: Out = Path("results/figure-4.2"),
    repetitions: Annotated[int, typer.Option(help="Seeded repetitions per sample size.")] = 10,
    quick: Annotated[bool, typer.Option(help="2 repetitions, sizes 10, 100, 400.")] = False,
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Thesis Figure 4.2: modular IRL against Bayesian IRL, policy agreement vs samples."""
    from pmirl.experiments import figure_4_2

    fields = {"n_repetitions": 2, "sample_sizes": (10, 100, 400)} if quick else {}
    config = figure_4_2.Config(**{"n_repetitions": repetitions, "seed": seed, **fields})
    _done(figure_4_2.run(config, out, progress=not quiet), out)


Data = Annotated[Path, typer.Option("--data", help="Data folder (vr-walking layout or tables).")]


def _data_experiment(name: str, data: Path, out: Path, quiet: bool, **fields) -> None:
    import importlib

    module = importlib.import_module(f"pmirl.experiments.{name}")
    config = module.Config(data=data, **fields)
    with _user_errors():
        summary = module.run(config, out, progress=not quiet)
    _done(summary, out)


@reproduce.command("table-4.2")
def reproduce_table_4_2(
    data: Data,
    out: Out = Path("results/table-4.2"),
    folds: Annotated[int, typer.Option(help="Cross-validation folds over trials.")] = 5,
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Thesis Table 4.2: modular vs Reflex vs Random agents on human walking data."""
    _data_experiment("table_4_2", data, out, quiet, n_folds=folds, seed=seed)


def _figure_command(number: str, doc: str) -> None:
    def command(
        data: Data,
        out: Out = Path(f"results/figure-{number}"),
        quiet: Quiet = False,
    ) -> None:
        _data_experiment(f"figure_{number.replace('.', '_')}", data, out, quiet)

    command.__doc__ = doc
    reproduce.command(f"figure-{number}")(command)


_figure_command("4.4", "Thesis Figure 4.4: human and agent trajectories per task.")
_figure_command("4.5", "Thesis Figure 4.5: targets and obstacles hit, humans vs agents.")
_figure_command("4.6", "Thesis Figure 4.6: log likelihood over the reward weights per task.")
_figure_command("4.7", "Thesis Figure 4.7: per-subject weights and discounts in task 4.")


@reproduce.command("recovery")
def reproduce_recovery(
    out: Out = Path("results/recovery"),
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Parameter recovery on synthetic subjects: errors and interval coverage."""
    from pmirl.experiments import recovery

    config = recovery.Config(seed=seed)
    _done(recovery.run(config, out, progress=not quiet), out)


Format = Annotated[str, typer.Option("--format", help="'auto', 'vr-walking' or 'table'.")]
Tasks = Annotated[list[int] | None, typer.Option("--task", help="Task(s) to use (repeatable).")]
Subjects = Annotated[
    list[str] | None, typer.Option("--subjects", help="Subject(s) to use (repeatable).")
]


def _read(data: Path, fmt: str, subjects, tasks):
    from pmirl.data.io import read_trials

    with _user_errors():
        trials, report = read_trials(data, format=fmt, subjects=subjects, tasks=tasks)
    console.print(report.summary())
    return trials


@app.command("fit")
def fit_command(
    data: Annotated[Path, typer.Argument(help="Data folder or file.")],
    out: Annotated[Path, typer.Option("--out", help="Output JSON file.")] = Path("fit.json"),
    fmt: Format = "auto",
    task: Tasks = None,
    subjects: Subjects = None,
    by: Annotated[str, typer.Option(help="'pooled' (thesis), 'subject' or 'trial'.")] = "pooled",
    method: Annotated[str, typer.Option(help="'cmaes' (thesis) or 'lbfgs'.")] = "cmaes",
    l1: Annotated[float, typer.Option(help="L1 weight on the rewards (eq. 2.7).")] = 0.0,
    radius: Annotated[bool, typer.Option(help="Fit a radius per module.")] = False,
    fixed_eta: Annotated[bool, typer.Option(help="Fix eta at 1 (the thesis).")] = False,
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Fit the modular navigation model (target, obstacle, path) to walking data."""
    from pmirl.navigation_fit import fit_study

    trials = _read(data, fmt, subjects, task)
    study = fit_study(
        trials,
        by=by,
        method=method,
        l1=l1,
        radius=radius,
        estimate_eta=not fixed_eta,
        random_state=seed,
        progress=not quiet,
    )
    print(study["table"])
    _json(out, study)
    console.print(f"[green]wrote[/green] {out}")


@app.command("evaluate")
def evaluate_command(
    data: Annotated[Path, typer.Argument(help="Data folder or file.")],
    out: Annotated[Path, typer.Option("--out", help="Output JSON file.")] = Path("evaluate.json"),
    fmt: Format = "auto",
    task: Tasks = None,
    subjects: Subjects = None,
    folds: Annotated[int, typer.Option(help="Cross-validation folds over trials.")] = 5,
    importance: Annotated[bool, typer.Option(help="Module importance (refits).")] = True,
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """Modular vs Reflex vs Random: angular difference and log likelihood, in-sample and CV."""
    from pmirl.evaluate import evaluate_study

    trials = _read(data, fmt, subjects, task)
    study = evaluate_study(
        trials, n_folds=folds, seed=seed, importance=importance, progress=not quiet
    )
    print(study["table"])
    _json(out, study)
    console.print(f"[green]wrote[/green] {out}")


@app.command("simulate")
def simulate_command(
    out: Out = Path("synthetic"),
    task: Annotated[list[int] | None, typer.Option("--task", help="Task(s), default all.")] = None,
    subjects: Annotated[int, typer.Option("--subjects", help="Synthetic subjects.")] = 4,
    trials: Annotated[int, typer.Option("--trials", help="Trials per subject and task.")] = 8,
    seed: Seed = 0,
) -> None:
    """Synthetic subjects with known parameters walking generated scenes (both formats)."""
    from pmirl.simulate import simulate_to_folder

    if out.exists() and any(out.iterdir()):
        console.print(
            f"[red]error:[/red] {out} is not empty: simulate into a new or empty folder "
            "(old trial files would be read together with the new ones)"
        )
        raise typer.Exit(2)

    paths = simulate_to_folder(task or [1, 2, 3, 4], subjects, trials, seed, out)
    for name, path in paths.items():
        console.print(f"{name}: {path}")


@app.command("demo")
def demo(
    out: Out = Path("pmirl-demo"),
    data: Annotated[Path | None, typer.Option(help="Real data folder (vr-walking layout).")] = None,
    quick: Annotated[bool, typer.Option(help="A smaller run, for a smoke test.")] = False,
    seed: Seed = 0,
    quiet: Quiet = False,
) -> None:
    """The main job: simulate a small study (or read --data), fit, evaluate, draw, report."""
    from pmirl.experiments import demo as demo_module

    config = demo_module.Config(data=data, quick=quick, seed=seed)
    with _user_errors():
        summary = demo_module.run(config, out, progress=not quiet)
    _done(summary, out)


def main() -> None:  # pragma: no cover - console entry point
    app()


def _json(path: Path, value: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=2))


if __name__ == "__main__":  # pragma: no cover
    main()
