"""``pmirl reproduce NAME``: one thesis table or figure, one command per registry entry.

The commands are generated from :data:`pmirl.experiments.registry.EXPERIMENTS`: each gets
``--out`` (checked before any work, ``--force`` to overwrite), ``--data`` when the experiment
reads data, ``--seed`` when its config is seeded, ``--quiet``, ``--scheduler`` / ``--workers``
when it fits more than one model (its work units then run on that Dask cluster) and the
experiment's own options.
There is no logic here that the registry lacks.
"""

from __future__ import annotations

import inspect
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from pmirl.cli._common import (
    DASK,
    Cluster,
    Data,
    Force,
    Out,
    Quiet,
    Seed,
    check_output,
    console,
)
from pmirl.experiments.registry import Experiment, ExperimentResult, Option, experiments

reproduce = typer.Typer(help="Reproduce a table or figure of the thesis.", no_args_is_help=True)


def _choice_type(option: Option) -> type:
    return StrEnum(option.name.title(), {c: c for c in option.choices})


def _annotation(option: Option) -> Any:
    kind = _choice_type(option) if option.choices else option.kind
    flag = "--" + option.name.replace("_", "-")
    if option.kind is list[str]:
        return Annotated[list[str] | None, typer.Option(flag, help=option.help)]
    if option.kind is bool:
        return Annotated[bool, typer.Option(f"{flag}/--no-{flag[2:]}", help=option.help)]
    return Annotated[kind, typer.Option(flag, help=option.help)]


def _parameters(experiment: Experiment) -> list[inspect.Parameter]:
    keyword = inspect.Parameter.KEYWORD_ONLY
    params = []
    if experiment.needs_data:
        params.append(inspect.Parameter("data", keyword, annotation=Data))
    params.append(inspect.Parameter("out", keyword, annotation=Out, default=experiment.out))
    for option in experiment.options:
        params.append(
            inspect.Parameter(
                option.name, keyword, annotation=_annotation(option), default=option.default
            )
        )
    if experiment.seeded:
        params.append(inspect.Parameter("seed", keyword, annotation=Seed, default=0))
    params.append(inspect.Parameter("force", keyword, annotation=Force, default=False))
    params.append(inspect.Parameter("quiet", keyword, annotation=Quiet, default=False))
    if experiment.many_fits:
        params += [
            inspect.Parameter(n, keyword, annotation=a, default=d) for n, a, d in DASK.options
        ]
    return params


def report(result: ExperimentResult, out: Path) -> None:
    """List what an experiment wrote (stderr)."""
    console.print(f"[green]wrote[/green] {out}")
    for path in result.files.values():
        console.print(f"  {path}")


def command(experiment: Experiment):
    """The ``pmirl reproduce`` command of one registry entry."""

    def run(**values: Any) -> None:
        out = check_output(Path(values.pop("out")), "dir", values.pop("force"))
        quiet = values.pop("quiet")
        cluster = DASK.value(values) if experiment.many_fits else Cluster()
        values = {k: (str(v) if isinstance(v, StrEnum) else v) for k, v in values.items()}
        config = experiment.config_from_options(**values)
        with cluster.context():
            result = experiment.run(config, out, progress=not quiet)
        report(result, out)

    run.__name__ = f"reproduce_{experiment.name.replace('-', '_').replace('.', '_')}"
    run.__doc__ = experiment.help
    run.__signature__ = inspect.Signature(_parameters(experiment))
    return run


for _experiment in experiments():
    reproduce.command(_experiment.name)(command(_experiment))
