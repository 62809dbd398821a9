"""Hydra structured configs: each config group is checked against the dataclass that uses it.

The settings are defined once, by the dataclasses where the code uses them (``crowdenv.env.EnvConfig``,
``predictor.train.TrainConfig``...). This module derives an OmegaConf schema from each (types OmegaConf
cannot hold, such as ``int | tuple[int, int]``, become ``Any``; tuples become lists) and stores it in
Hydra's ConfigStore under ``schema/``; the YAML of a group names it first in its ``defaults:``, so a
mistyped value or an unknown key is refused while Hydra composes, and the ranges are checked by the
dataclass's ``__post_init__`` when :func:`pipelines.config.build` makes it.

Fields that a pipeline sets itself (``seed``, from the top-level ``seed``) are left out of the schemas.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Sequence
from typing import Any, Callable, Optional

from hydra.core.config_store import ConfigStore

PRIMITIVES = (int, float, bool, str)
INJECTED = ("seed",)  # set by the pipelines from the top-level `seed`


def omegaconf_type(hint: Any) -> Any:
    """The closest annotation OmegaConf 2.3 accepts for ``hint``."""
    if hint in PRIMITIVES:
        return hint
    if dataclasses.is_dataclass(hint):
        return schema_of(hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1 and len(args) == 2 and rest[0] in PRIMITIVES:
            return Optional[rest[0]]
        return Any
    if hint is list or origin is list or origin is tuple or origin is Sequence:
        items = {a for a in args if a is not Ellipsis}
        if len(items) == 1 and next(iter(items)) in PRIMITIVES:
            return list[next(iter(items))]
        return list[Any]
    return Any


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _default(f: dataclasses.Field, hint: Any) -> dataclasses.Field:
    if dataclasses.is_dataclass(hint):
        nested = schema_of(hint)
        return dataclasses.field(default_factory=nested)
    if f.default is not dataclasses.MISSING:
        value = _plain(f.default)
    elif f.default_factory is not dataclasses.MISSING:
        value = _plain(f.default_factory())
    else:
        return dataclasses.field()
    if isinstance(value, list):
        return dataclasses.field(default_factory=lambda value=value: list(value))
    return dataclasses.field(default=value)


_SCHEMAS: dict[tuple, type] = {}


def schema_of(cls: type, drop: tuple[str, ...] = INJECTED,
              extra: tuple[tuple[str, Any, Any], ...] = ()) -> type:
    """A dataclass with ``cls``'s fields (less ``drop``, plus ``extra`` (name, type, default)) that
    OmegaConf can type-check; it only checks types, ``cls`` itself checks the values."""
    key = (cls, drop, extra)
    if key not in _SCHEMAS:
        hints = typing.get_type_hints(cls)
        fields: list[tuple[str, Any, dataclasses.Field]] = []
        for f in dataclasses.fields(cls):
            if f.init and f.name not in drop:
                fields.append((f.name, omegaconf_type(hints[f.name]), _default(f, hints[f.name])))
        for name, hint, default in extra:
            fields.append((name, hint, dataclasses.field(default_factory=hint) if dataclasses.is_dataclass(hint)
                           else dataclasses.field(default=default)))
        _SCHEMAS[key] = dataclasses.make_dataclass(f"{cls.__name__}Schema", fields)
    return _SCHEMAS[key]


def group_schema(name: str, parts: dict[str, type | tuple[Any, Any]]) -> type:
    """A group's node: ``parts`` maps a key to a schema (a nested node) or to (type, default)."""
    fields = []
    for key, part in parts.items():
        if isinstance(part, tuple):
            fields.append((key, part[0], dataclasses.field(default=part[1])))
        else:
            fields.append((key, part, dataclasses.field(default_factory=part)))
    return dataclasses.make_dataclass(name, fields)


def store(path: str, package: str, node: type) -> None:
    """Store ``node`` as ``schema/<path>`` for ``package`` (a YAML names it as ``/schema/<path>``)."""
    group, _, name = f"schema/{path}".rpartition("/")
    ConfigStore.instance().store(group=group, name=name, node=node, package=package)


def register_stage1() -> None:
    """env/, algo/ and the top-level ``features`` of conf/stage1.yaml."""
    from attention_rl.features import FeatureSpec
    from attention_rl.imitation import ImitationConfig
    from attention_rl.rl import RLConfig
    from attention_rl.sb3_dqn import DQNConfig
    from crowdenv.env import EnvConfig

    imitation = schema_of(ImitationConfig)
    store("env", "env", schema_of(EnvConfig))
    store("algo/sarl", "algo", group_schema("SarlSchema", {
        "name": (str, "sarl"), "imitation": imitation, "rl": schema_of(RLConfig)}))
    store("algo/sb3_dqn", "algo", group_schema("Sb3DqnSchema", {
        "name": (str, "sb3_dqn"), "imitation": imitation,
        # how often the pipeline saves the SB3 model (not an SB3 setting, so not in DQNConfig)
        "dqn": schema_of(DQNConfig, extra=(("checkpoint_every_steps", int, 10_000),))}))
    store("features", "features", schema_of(FeatureSpec))


def register_stage2() -> None:
    """data/, predictor/ and the top-level ``train`` of conf/stage2.yaml (also evaluate's and predict's data)."""
    from predictor.data import DataConfig
    from predictor.model import ModelConfig
    from predictor.own_data import FilesConfig
    from predictor.synthetic import SyntheticConfig
    from predictor.train import TrainConfig

    name = (("name", str, "eth_ucy"),)
    store("data/eth_ucy", "data", schema_of(DataConfig, extra=name))
    store("data/synthetic", "data", schema_of(DataConfig, extra=(("name", str, "synthetic"),
                                                                 ("synthetic", schema_of(SyntheticConfig, drop=()), None))))
    store("data/files", "data", schema_of(FilesConfig, extra=(("name", str, "files"),)))
    store("predictor/social_lstm", "predictor", schema_of(ModelConfig, extra=(("name", str, "social_lstm"),)))
    store("train", "train", schema_of(TrainConfig))


REGISTER: dict[str, Callable[[], None]] = {"stage1": register_stage1, "stage2": register_stage2,
                                           "evaluate": register_stage2, "predict": register_stage2}


def register(stage: str) -> None:
    """Store the schemas that ``conf/<stage>.yaml`` names (before Hydra composes it)."""
    REGISTER[stage]()
