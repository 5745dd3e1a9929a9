"""Tests' view of the command line: every leaf command of ``pmirl``."""

from __future__ import annotations

import typer

from pmirl.cli import app


def commands(group=None, path=()):
    """Every leaf command of the CLI as its argument path, e.g. ``("reproduce", "table-4.1")``."""
    group = group or typer.main.get_command(app)
    for name, command in sorted(group.commands.items()):
        if hasattr(command, "commands"):
            yield from commands(command, (*path, name))
        else:
            yield (*path, name), command
