"""``pmirl report DIR``: the study browser of an output folder (``DIR/report.html``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pmirl.cli._common import (
    Force,
    Quiet,
    Seed,
    _user_errors,
    check_output,
    console,
)


def register(app: typer.Typer) -> None:
    """Add the ``report`` command to ``app``."""
    app.command("report")(report_command)


def report_command(
    folder: Annotated[
        Path, typer.Argument(help="Output folder of pmirl demo, fit, evaluate or reproduce.")
    ],
    data: Annotated[
        Path | None,
        typer.Option("--data", help="The data the results were computed from, if not recorded."),
    ] = None,
    cutoff_start: Annotated[
        int | None,
        typer.Option(
            "--cutoff-start",
            min=0,
            help="Samples dropped at the start of each trial (default: what the results "
            "record, else the thesis's 5).",
        ),
    ] = None,
    cutoff_end: Annotated[
        int | None,
        typer.Option(
            "--cutoff-end",
            min=0,
            help="Samples dropped at the end of each trial (default: what the results record, "
            "else the thesis's 15).",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="The page to write (default DIR/report.html).")
    ] = None,
    intervals: Annotated[
        bool, typer.Option(help="Compute Wald intervals of the parameters.")
    ] = True,
    seed: Seed = 0,
    force: Force = False,
    quiet: Quiet = False,
) -> None:
    """One self-contained HTML page: every trial with the model's predictions, and the fits."""
    from pmirl.browser.page import REPORT_NAME, SIZE_LIMIT_BYTES, write_report

    target = check_output(out or folder / REPORT_NAME, "file", force)
    with _user_errors():
        path = write_report(
            folder,
            data=data,
            path=target,
            seed=seed,
            intervals=intervals,
            progress=not quiet,
            drop_first=cutoff_start,
            drop_last=cutoff_end,
        )
    size = path.stat().st_size
    console.print(f"[green]wrote[/green] {path} ({size / 1e6:.1f} MB)")
    if size > SIZE_LIMIT_BYTES:
        console.print(f"[yellow]warning:[/yellow] the page is over {SIZE_LIMIT_BYTES / 1e6:.0f} MB")
