"""One validation step between Hydra's config tree and the typed dataclasses of each package.

Every pipeline turns its config groups into dataclasses through :func:`build` before any work starts,
so a typo or a bad value is refused at once with the full key (``env.time_step``), not hours later.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from omegaconf import DictConfig, OmegaConf

from attention_rl import artifacts
# one implementation each, re-exported for pipelines: ResumeError is raised by attention_rl.training
# (stage 1 resume checks) and answered by pipelines.cli like every user error
from attention_rl.artifacts import ResumeError  # noqa: F401
from attention_rl.scorer import code_revision  # noqa: F401

T = TypeVar("T")


class UserError(ValueError):
    """A mistake of the user's (a config value, a file, a folder); the message names what is wrong.

    The commands answer it with one line on stderr and exit status 2 (:mod:`pipelines.cli`)."""


class ConfigError(UserError):
    """A config value that cannot be used; the message names the full key."""


def to_plain(node: Any) -> Any:
    """Resolve interpolations and drop OmegaConf types so dataclasses get plain lists and dicts."""
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node


def build(cls: type[T], node: Any, prefix: str, ignore: tuple[str, ...] = ()) -> T:
    """Instantiate dataclass ``cls`` from config ``node``; unknown keys and bad values name ``prefix.key``."""
    values = to_plain(node) or {}
    if not isinstance(values, dict):
        raise ConfigError(f"{prefix}: expected a mapping, got {type(values).__name__}")
    fields = {field.name for field in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - fields - set(ignore))
    if unknown:
        raise ConfigError(
            f"unknown config key(s) {', '.join(f'{prefix}.{k}' for k in unknown)}; "
            f"valid keys: {', '.join(sorted(fields))}"
        )
    kwargs = {key: value for key, value in values.items() if key in fields}
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as error:
        message = str(error)
        raise ConfigError(f"{prefix}: {message}") from error


def require_positive(values: dict[str, Any], prefix: str) -> None:
    """Counts and sizes that must be > 0 (episodes, epochs, batch sizes...)."""
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{prefix}.{key} must be a number, got {value!r}")
        if value <= 0:
            raise ConfigError(f"{prefix}.{key} must be > 0, got {value!r}")


def require_int(values: dict[str, Any], prefix: str, minimum: int = 1) -> None:
    """Counts that must be whole numbers >= ``minimum`` (2.5 episodes is a typo, not a request)."""
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{prefix}.{key} must be an integer, got {value!r}")
        if value < minimum:
            raise ConfigError(f"{prefix}.{key} must be >= {minimum}, got {value!r}")


def require_range(values: dict[str, Any], prefix: str, low: float, high: float, low_open: bool = False) -> None:
    """Probabilities and discounts: a number in [low, high] (or (low, high] with ``low_open``)."""
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            raise ConfigError(f"{prefix}.{key} must be a number, got {value!r}")
        if value > high or value < low or (low_open and value == low):
            interval = f"{'(' if low_open else '['}{low}, {high}]"
            raise ConfigError(f"{prefix}.{key} must be in {interval}, got {value!r}")


def seed_everything(seed: int) -> None:
    """One seed drives Python, numpy and torch (the environment and action space take it at reset);
    a bad seed is a config error."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    artifacts.seed_everything(seed)


def set_threads(num_threads: int | None) -> None:
    """Torch intra-op threads; in a parallel sweep each job gets one core."""
    import torch

    if num_threads:
        torch.set_num_threads(int(num_threads))


def repo_root() -> Path:
    """The checkout holding this package (for defaults such as the shipped scorer)."""
    return Path(__file__).resolve().parent.parent


def env_flag(name: str) -> bool:
    return os.environ.get(name, "").lower() in ("1", "true", "yes")
