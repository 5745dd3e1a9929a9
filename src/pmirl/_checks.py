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
