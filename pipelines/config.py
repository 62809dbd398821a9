"""One validation step between Hydra's config tree and the typed dataclasses of each package.

Every pipeline turns its config groups into dataclasses through :func:`build` before any work starts,
so a typo or a bad value is refused at once with the full key (``env.time_step``), not hours later.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from types import SimpleNamespace
from typing import Any, TypeVar

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException, ValidationError

from attention_rl import artifacts, checks

# one implementation each, re-exported for pipelines: ResumeError is raised by attention_rl.training
# (stage 1 resume checks) and answered by pipelines.cli like every user error
from attention_rl.artifacts import ResumeError  # noqa: F401
from attention_rl.scorer import code_revision  # noqa: F401
from pipelines.schema import register

T = TypeVar("T")


class UserError(ValueError):
    """A mistake of the user's (a config value, a file, a folder); the message names what is wrong.

    The commands answer it with one line on stderr and exit status 2 (:mod:`pipelines.cli`)."""


class ConfigError(UserError):
    """A config value that cannot be used; the message names the full key."""


OMEGACONF_KINDS = {"Integer": "an integer", "Float": "a number", "Boolean": "true or false", "String": "a string"}


def schema_error(error: BaseException) -> ConfigError | None:
    """OmegaConf's complaint (found in ``error`` or its causes, e.g. inside Hydra's ConfigCompositionException)
    about a value or key that a schema refused, as one sentence naming the full key; None if there is none."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, OmegaConfBaseException) and getattr(error, "full_key", None):
            break
        error = error.__cause__ or error.__context__  # type: ignore[assignment]
    else:
        return None
    key = error.full_key
    first = (str(error).strip().splitlines() or [type(error).__name__])[0].strip()
    if isinstance(error, (ConfigKeyError, ConfigAttributeError)):
        schema = getattr(error, "object_type", None)
        if not dataclasses.is_dataclass(schema):
            return None  # a node without a schema: Hydra's own message (it suggests +key=...) says it best
        return ConfigError(f"unknown config key {key}; valid keys: "
                           f"{', '.join(sorted(f.name for f in dataclasses.fields(schema)))}")
    kind = next((text for name, text in OMEGACONF_KINDS.items() if first.endswith(f"converted to {name}")), None)
    if isinstance(error, ValidationError) and kind is not None:
        return ConfigError(f"{key} must be {kind}, got {error.value!r}")
    return ConfigError(f"{key}: {first}")


def to_plain(node: Any) -> Any:
    """Resolve interpolations and drop OmegaConf types so dataclasses get plain lists and dicts."""
    if isinstance(node, DictConfig) or OmegaConf.is_config(node):
        return OmegaConf.to_container(node, resolve=True)
    return node


def build(cls: type[T], node: Any, prefix: str, ignore: tuple[str, ...] = ()) -> T:
    """Instantiate dataclass ``cls`` from config ``node``; unknown keys and bad values name ``prefix.key``.

    Hydra has already checked the types and keys of the groups with a schema (:mod:`pipelines.schema`);
    this still refuses unknown keys of a node composed without one, and the ranges are ``cls.__post_init__``'s."""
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
        raise ConfigError(keyed(str(error), prefix, fields)) from error


def keyed(message: str, prefix: str, fields: set[str]) -> str:
    """``episodes must be >= 1`` -> ``algo.rl.episodes must be >= 1``; a message that already names its
    key (``train.lr must be > 0``) or names none gets ``prefix: `` in front."""
    head = message.split(" ", 1)[0].split("=", 1)[0]
    if head in fields:
        return f"{prefix}.{message}"
    if head.startswith(f"{prefix}.") or head.startswith(f"{prefix.rsplit('.', 1)[-1]}."):
        return message
    return f"{prefix}: {message}"


def require_positive(values: dict[str, Any], prefix: str) -> None:
    """Settings of a node without a dataclass (``eval``) that must be > 0 (attention_rl.checks' rule)."""
    _check(checks.require_positive, values, prefix)


def require_int(values: dict[str, Any], prefix: str, minimum: int = 1) -> None:
    """Counts of a node without a dataclass (``eval``): whole numbers >= ``minimum``."""
    _check(checks.require_int, values, prefix, minimum=minimum)


def _check(rule: Any, values: dict[str, Any], prefix: str, **kwargs: Any) -> None:
    try:
        rule(SimpleNamespace(**values), tuple(values), **kwargs)
    except ValueError as error:
        raise ConfigError(f"{prefix}.{error}") from error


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


def compose_stage(stage: str, overrides: list[str]) -> Any:
    """The job config ``python -m pipelines.<stage> <overrides>`` would see (``${hydra:...}`` resolvable)."""
    register(stage)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(repo_root() / "conf"), version_base="1.3"):
        try:
            cfg = compose(config_name=stage, overrides=overrides, return_hydra_config=True)
        except Exception as error:  # a value or key a schema refuses: the same message as the commands give
            refused = schema_error(error)
            if refused is None:
                raise
            raise refused from error
    HydraConfig.instance().set_config(cfg)
    return cfg
