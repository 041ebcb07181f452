"""What installed packages contribute to the commands: the ``forte_gym.commands`` entry points.

``train-scope``, ``import-scope`` and ``train-height`` drive code that lives outside
``forte_gym`` (the baselines). The core never imports such a package by name: each one declares
in its ``setup.py`` an entry point of the group ``forte_gym.commands`` that loads a mapping
hook name -> ``"module:attr"`` (imported on first use) or the object itself. This project's
``setup.py`` declares ``baselines = baselines.nav_methods:COMMAND_HOOKS``; the hooks the
commands ask for:

* ``scope.methods`` (the SCOPE-family method names), ``scope.recipes`` (the training recipes
  by name), ``scope.train_config`` (the training configuration class, ``from_recipe``),
  ``scope.train`` (the training run), ``scope.import_reference`` (a reference checkpoint to our
  weights) and ``scope.load_network`` (our weights back to a network);
* ``height.train_config`` and ``height.train``: the HEIGHT-style agent's training.
"""
from __future__ import annotations

import importlib
from functools import lru_cache
from typing import Any

__all__ = ["ENTRY_POINT_GROUP", "hook", "available_hooks"]

ENTRY_POINT_GROUP = "forte_gym.commands"


@lru_cache(maxsize=1)
def available_hooks() -> dict[str, Any]:
    """Every contributed hook by name (``"module:attr"`` strings not imported yet).

    Every distribution's metadata is read, not only the first of each name: a stale copy of a
    project's metadata (an old ``*.egg-info`` in the working directory) would otherwise hide
    the entry points of the installed one; the same entry point in two copies counts once."""
    from importlib.metadata import distributions

    out: dict[str, Any] = {}
    seen: set[tuple[str, str]] = set()
    eps = [ep for d in distributions() for ep in d.entry_points if ep.group == ENTRY_POINT_GROUP]
    for ep in eps:
        if (ep.name, ep.value) in seen:
            continue
        seen.add((ep.name, ep.value))
        table = ep.load()
        for name, target in (table() if callable(table) else table).items():
            if name in out:
                raise ValueError(f"command hook {name!r} is contributed twice (entry point {ep.name!r})")
            out[name] = target
    return out


def hook(name: str) -> Any:
    """The object the hook ``name`` names; ``SystemExit`` when no installed package contributes it."""
    target = available_hooks().get(name)
    if target is None:
        raise SystemExit(f"no installed package contributes the command hook {name!r} (entry-point group "
                         f"{ENTRY_POINT_GROUP!r}; the baselines declare it: pip install -e .)")
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)
