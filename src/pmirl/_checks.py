"""Validation of settings: one message format for a value outside its allowed choices."""

from __future__ import annotations

from collections.abc import Collection


def check_choice(name: str, value: object, choices: Collection, where: str = "") -> None:
    """Raise a ValueError naming the setting when ``value`` is not one of ``choices``.

    Args:
        name: the setting's name as the user wrote it (``"chain_method"``).
        value: the value given.
        choices: the allowed values.
        where: what holds the setting (``"Sampler"``), put before the message.

    Raises:
        ValueError: ``"Sampler: chain_method must be one of (...), got 'x'"``.
    """
    if value not in choices:
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}{name} must be one of {tuple(choices)}, got {value!r}")


def check_master_seed(name: str, given: int, default: int, master: int, where: str = "") -> None:
    """Refuse a nested seed that was set to something other than the master seed, which
    replaces it (a value left at its ``default`` is taken as not set).

    Raises:
        ValueError: ``"Config: sbc.seed = 5 differs from the master seed 2; ..."``.
    """
    if given not in (default, master):
        prefix = f"{where}: " if where else ""
        raise ValueError(
            f"{prefix}{name} = {given} differs from the master seed {master}; set the master "
            "seed (Config.seed, --seed): it seeds everything"
        )
