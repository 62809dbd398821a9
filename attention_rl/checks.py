"""Range checks for the settings dataclasses' ``__post_init__`` (one place for each rule).

A message starts with the field's name (``episodes must be >= 1, got 0``): ``pipelines.config.build`` puts
the config path in front of it (``algo.rl.episodes must be >= 1, got 0``).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def require_int(obj: Any, names: tuple[str, ...], minimum: int = 1) -> None:
    """Counts: whole numbers >= ``minimum`` (2.5 episodes is a typo, not a request)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        if value < minimum:
            raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


def require_positive(obj: Any, names: tuple[str, ...]) -> None:
    """Rates and sizes that must be > 0."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name} must be a number, got {value!r}")
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")


def require_range(obj: Any, names: tuple[str, ...], low: float, high: float, low_open: bool = False) -> None:
    """Probabilities and discounts: a number in [low, high] (or (low, high] with ``low_open``)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            raise ValueError(f"{name} must be a number, got {value!r}")
        if value > high or value < low or (low_open and value == low):
            interval = f"{'(' if low_open else '['}{low}, {high}]"
            raise ValueError(f"{name} must be in {interval}, got {value!r}")


def require_choice(obj: Any, name: str, allowed: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
