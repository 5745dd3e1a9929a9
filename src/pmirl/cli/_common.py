"""Shared pieces of the ``pmirl`` commands: options, choices, output checks, error handling.

Conventions every command follows (one place, so they cannot drift apart):

- Choices (``--by``, ``--method``, ``--objects``, ``--format``, ``--intervals``) are
  :class:`enum.StrEnum` types: typer checks them when the command line is parsed and lists
  the allowed values in the message. A member *is* its string (``Method.cmaes == "cmaes"``).
- Outputs are checked before any work (:func:`check_output`): one overwrite policy for every
  command, a non-empty output folder or an existing output file is refused unless
  ``--force``; a folder given where a file is expected (or the reverse) is an error.
- Results go to standard output, progress bars and messages to standard error (``console``).
- Errors (:class:`PmirlGroup`): a user error (bad data, option or path: ``ValueError``,
  ``OSError``) ends with one ``error:`` line and exit code 2; any other exception is an
  internal error, reported in one line that points to ``--debug`` (exit code 1);
  ``pmirl --debug ...`` (or ``--debug`` anywhere on the line, or ``PMIRL_DEBUG=1``) shows
  the traceback instead.
- Cut-offs (``--cutoff-start``, ``--cutoff-end``) are an analysis setting with one default
  for both formats (:data:`pmirl.data.trial.DEFAULT_CUTOFFS`, the thesis's 5 and 15 samples).
- Options that travel together are :class:`OptionGroup` s, added to a command by
  :func:`with_options` and handed to it as one object: :data:`READING` (``--format``,
  ``--subjects``, the cut-offs: a :class:`Reading`), :data:`CUTOFFS`, :data:`RUN` (``--seed``,
  ``--quiet``, ``--force``: a :class:`Run`) and :data:`DASK` (``--scheduler``, ``--workers``:
  a :class:`Cluster`, the Dask cluster of every command that fits more than one model).
"""

from __future__ import annotations

import inspect
import os
import sys
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from pmirl.data.trial import DEFAULT_CUTOFFS

console = Console(stderr=True)


# ----- choices -------------------------------------------------------------------------------


class ReadFormat(StrEnum):
    """Data formats (:func:`pmirl.data.io.read_trials`)."""

    auto = "auto"
    vr_walking = "vr-walking"
    table = "table"


class Grouping(StrEnum):
    """How trials are grouped into fits (:func:`pmirl.navigation.fit.group_trials`)."""

    pooled = "pooled"
    subject = "subject"
    trial = "trial"


class Optimizer(StrEnum):
    """Optimizers (:data:`pmirl.fitting.METHODS`)."""

    cmaes = "cmaes"
    lbfgs = "lbfgs"


class ObjectMode(StrEnum):
    """How a module combines its objects (:data:`pmirl.modules.OBJECT_MODES`)."""

    nearest = "nearest"
    sum = "sum"


class IntervalMethod(StrEnum):
    """Interval methods (:data:`pmirl.fitting.INTERVAL_METHODS`)."""

    profile = "profile"
    hessian = "hessian"


# ----- shared options ------------------------------------------------------------------------

Out = Annotated[Path, typer.Option("--out", help="Output folder.")]
Seed = Annotated[int, typer.Option("--seed", help="Master random seed (every random step).")]
Quiet = Annotated[
    bool, typer.Option("--quiet", help="No progress bars, no read report (errors still shown).")
]
Data = Annotated[Path, typer.Option("--data", help="Data folder (vr-walking layout or tables).")]
Format = Annotated[ReadFormat, typer.Option("--format", help="Data format.")]
Tasks = Annotated[list[int] | None, typer.Option("--task", help="Task(s) to use (repeatable).")]
Subjects = Annotated[
    list[str] | None, typer.Option("--subjects", help="Subject(s) to use (repeatable).")
]
By = Annotated[Grouping, typer.Option("--by", help="One fit per task: pooled (thesis), ...")]
Method = Annotated[Optimizer, typer.Option("--method", help="Optimizer (cmaes: the thesis).")]
Objects = Annotated[
    ObjectMode, typer.Option("--objects", help="Module objects: nearest (thesis) or sum.")
]
Intervals = Annotated[
    IntervalMethod | None,
    typer.Option("--intervals", help="Likelihood intervals of every parameter (95%)."),
]
Force = Annotated[
    bool, typer.Option("--force", help="Overwrite an existing output (default: refuse).")
]
Debug = Annotated[bool, typer.Option("--debug", help="Show the traceback of an internal error.")]
Scheduler = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Run the work units on the Dask cluster of this scheduler (e.g. tcp://host:8786).",
    ),
]
Workers = Annotated[
    int | None,
    typer.Option(
        "--workers", min=1, help="Run the work units on a local Dask cluster of N processes."
    ),
]
CutoffStart = Annotated[
    int,
    typer.Option(
        "--cutoff-start", min=0, help="Samples dropped at the start of each trial (thesis: 5)."
    ),
]
CutoffEnd = Annotated[
    int,
    typer.Option(
        "--cutoff-end", min=0, help="Samples dropped at the end of each trial (thesis: 15)."
    ),
]
CUTOFF_START, CUTOFF_END = DEFAULT_CUTOFFS
"""Defaults of :data:`CutoffStart` and :data:`CutoffEnd` (both formats)."""


# ----- option groups -------------------------------------------------------------------------


@dataclass(frozen=True)
class OptionGroup:
    """Options several commands take, handed to a command as one object (:func:`with_options`).

    Attributes:
        name: the command's keyword that receives the object.
        build: the object of the options' values (called with them as keywords).
        options: ``(parameter, annotation, default)`` of each option, in ``--help`` order.
    """

    name: str
    build: Callable[..., Any]
    options: tuple[tuple[str, Any, Any], ...]

    def value(self, values: dict) -> Any:
        """The group's object; its options' values are taken out of ``values``."""
        return self.build(**{name: values.pop(name) for name, _, _ in self.options})


def with_options(*groups: OptionGroup) -> Callable:
    """Decorator: the command takes every option of ``groups`` (after its own) and receives
    one object per group, by the group's name.

    ``@with_options(READING, RUN)`` on ``def fit(data, ..., reading: Reading, run: Run)`` gives
    ``pmirl fit --format ... --seed ... --force`` and calls ``fit(data, ..., reading=Reading(...),
    run=Run(...))``.
    """
    names = {g.name for g in groups}

    def decorate(command: Callable) -> Callable:
        own = inspect.signature(command, eval_str=True).parameters.values()
        parameters = [p for p in own if p.name not in names] + [
            inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=kind, default=d)
            for g in groups
            for name, kind, d in g.options
        ]

        def run(**values: Any) -> Any:
            grouped = {g.name: g.value(values) for g in groups}
            return command(**values, **grouped)

        for attribute in ("__name__", "__qualname__", "__module__", "__doc__"):
            setattr(run, attribute, getattr(command, attribute))
        run.__signature__ = inspect.Signature(parameters)
        run.__annotations__ = {p.name: p.annotation for p in parameters}
        return run

    return decorate


@dataclass(frozen=True)
class Reading:
    """How a command reads its data: ``--format``, ``--subjects`` and the cut-offs."""

    fmt: str = "auto"
    subjects: list[str] | None = None
    cutoffs: tuple[int, int] = DEFAULT_CUTOFFS

    def read(self, data: Path, tasks, quiet: bool = False):
        """The trials of ``tasks`` (None: all) and the read report (:func:`_read`)."""
        return _read(data, self.fmt, self.subjects, tasks, self.cutoffs, quiet)


@dataclass(frozen=True)
class Run:
    """``--seed``, ``--quiet`` and ``--force``."""

    seed: int = 0
    quiet: bool = False
    force: bool = False


@dataclass(frozen=True)
class Cluster:
    """``--scheduler`` / ``--workers``: where the command's work units run
    (:func:`pmirl.parallel.cluster`; neither: in this process)."""

    scheduler: str | None = None
    workers: int | None = None

    def context(self):
        """The :func:`pmirl.parallel.cluster` block the command runs in."""
        from pmirl import parallel

        return parallel.cluster(scheduler=self.scheduler, workers=self.workers)


_CUTOFF_OPTIONS = (
    ("cutoff_start", CutoffStart, CUTOFF_START),
    ("cutoff_end", CutoffEnd, CUTOFF_END),
)
CUTOFFS = OptionGroup(
    "cutoffs", lambda cutoff_start, cutoff_end: (cutoff_start, cutoff_end), _CUTOFF_OPTIONS
)
"""``--cutoff-start``, ``--cutoff-end`` -> ``cutoffs: tuple[int, int]``."""
READING = OptionGroup(
    "reading",
    lambda fmt, subjects, cutoff_start, cutoff_end: Reading(
        str(fmt), subjects, (cutoff_start, cutoff_end)
    ),
    (("fmt", Format, ReadFormat.auto), ("subjects", Subjects, None), *_CUTOFF_OPTIONS),
)
"""``--format``, ``--subjects``, the cut-offs -> ``reading: Reading``."""
RUN = OptionGroup("run", Run, (("seed", Seed, 0), ("quiet", Quiet, False), ("force", Force, False)))
"""``--seed``, ``--quiet``, ``--force`` -> ``run: Run``."""
DASK = OptionGroup("cluster", Cluster, (("scheduler", Scheduler, None), ("workers", Workers, None)))
"""``--scheduler``, ``--workers`` -> ``cluster: Cluster`` (every command that fits more than one
model)."""


# ----- errors --------------------------------------------------------------------------------

USER_ERRORS = (ValueError, OSError)
"""Exceptions that are the user's (data, options, paths): one message, exit code 2."""

_CLICK_ERRORS = tuple(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException") + (
    typer.Exit,
    typer.Abort,
)


class PmirlGroup(TyperGroup):
    """The root command group: turns exceptions into one-line messages (module docstring)."""

    debug = False

    def main(self, args=None, *rest, **kwargs):
        args = list(sys.argv[1:] if args is None else args)
        head = args[: args.index("--")] if "--" in args else args
        if "--debug" in head:
            args.remove("--debug")
            self.debug = True
        return super().main(args, *rest, **kwargs)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (*_CLICK_ERRORS, KeyboardInterrupt):
            raise
        except Exception as err:
            if self.debug or os.environ.get("PMIRL_DEBUG"):
                raise
            if isinstance(err, USER_ERRORS):
                error(_describe(err))
                raise typer.Exit(2) from err
            console.print(
                "[red]internal error[/red]",
                escape(
                    f"({type(err).__name__}: {err}); this is a bug in pmirl: run again with "
                    "--debug for the traceback and report it"
                ),
                highlight=False,
                soft_wrap=True,
            )
            raise typer.Exit(1) from err


@contextmanager
def _user_errors():
    """Bad input ends with its message and exit code 2 (:class:`PmirlGroup` does this for every
    command; kept for commands that want it locally)."""
    try:
        yield
    except USER_ERRORS as err:
        error(_describe(err))
        raise typer.Exit(2) from err


def error(message: str) -> None:
    """Print ``error: message`` on stderr (the message verbatim: no rich markup, no wrapping)."""
    console.print("[red]error:[/red]", escape(message), highlight=False, soft_wrap=True)


def _describe(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename and str(err.filename) not in str(err):
        return f"{err.filename}: {err.strerror or err}"
    if isinstance(err, OSError) and err.strerror:
        return f"{err.filename}: {err.strerror}" if err.filename else err.strerror
    return str(err)


def _version(value: bool) -> None:
    if value:
        from pmirl import __version__

        print(f"pmirl {__version__}")
        raise typer.Exit()


Version = Annotated[
    bool,
    typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
]


# ----- outputs -------------------------------------------------------------------------------


def check_output(path: Path, kind: str, force: bool) -> Path:
    """Check an output path before any work (module docstring: one overwrite policy).

    Args:
        path: the output.
        kind: ``"dir"`` (an output folder) or ``"file"``.
        force: allow overwriting an existing file or a non-empty folder.

    Returns:
        ``path``.

    Raises:
        typer.BadParameter: the path is of the wrong kind, sits under a file, or exists and
            ``force`` is False.
    """
    path = Path(path)
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise typer.BadParameter(
                f"{path}: {parent} is a file, not a folder", param_hint="--out"
            )
    if kind == "file":
        if path.is_dir():
            raise typer.BadParameter(
                f"{path} is a folder; give a file name (e.g. {path / 'fit.json'})",
                param_hint="--out",
            )
        if path.exists() and not force:
            raise typer.BadParameter(
                f"{path} exists; use --force to overwrite it", param_hint="--out"
            )
        return path
    if path.exists() and not path.is_dir():
        raise typer.BadParameter(f"{path} is a file; give a folder", param_hint="--out")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise typer.BadParameter(
            f"{path} is not empty; use --force to overwrite its files (or give a new folder)",
            param_hint="--out",
        )
    return path


def sibling(path: Path, suffix: str) -> Path:
    """``path`` with another suffix (``fit.json`` -> ``fit.csv``): the other outputs of a file
    output."""
    return path.with_suffix(suffix)


def check_file_outputs(path: Path, suffixes: tuple[str, ...], force: bool) -> list[Path]:
    """:func:`check_output` on ``path`` and its siblings with ``suffixes``."""
    paths = [path, *(sibling(path, s) for s in suffixes)]
    for p in paths:
        check_output(p, "file", force)
    return paths


def _done(summary: dict | None, out: Path) -> None:
    console.print("[green]wrote[/green]", escape(str(out)), highlight=False, soft_wrap=True)
    files = (summary or {}).get("files") or []
    for f in files.values() if isinstance(files, dict) else files:
        console.print(f"  {f}", markup=False, highlight=False, soft_wrap=True)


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


def _read(
    data: Path,
    fmt: str,
    subjects,
    tasks,
    cutoffs: tuple[int, int] = DEFAULT_CUTOFFS,
    quiet: bool = False,
):
    """Read trials (:func:`pmirl.data.io.read_trials`); the read report goes to stderr."""
    from pmirl.data.io import read_trials

    trials, report = read_trials(
        data,
        format=str(fmt),
        subjects=subjects,
        tasks=tasks,
        drop_first=cutoffs[0],
        drop_last=cutoffs[1],
    )
    if not quiet:
        console.print(report.summary(), markup=False, highlight=False, soft_wrap=True)
    return trials, report


def _json(path: Path, value: dict) -> None:
    from pmirl.report import write_json

    write_json(path, value)
