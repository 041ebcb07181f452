"""Strict configuration: frozen dataclasses built from kwargs where a misspelt key is an error."""
from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(TypeError, ValueError):
    """An unknown or ill-typed configuration key."""


def strict_replace(cfg: T, **overrides: Any) -> T:
    """``dataclasses.replace`` that names the unknown keys (and the valid ones) on a typo."""
    names = {f.name for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key(s) {unknown} for {type(cfg).__name__}; valid keys: {sorted(names)}"
        )
    return dataclasses.replace(cfg, **overrides)  # type: ignore[type-var]


def from_kwargs(cls: type[T], **kwargs: Any) -> T:
    """Build dataclass ``cls`` from kwargs, rejecting unknown keys with a helpful message."""
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key(s) {unknown} for {cls.__name__}; valid keys: {sorted(names)}"
        )
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-friendly dict of a (nested) dataclass config."""
    return dataclasses.asdict(cfg)
