"""The registry of navigation methods: one name -> factory table for every method.

``make_policy(name, **options)`` builds any registered method, as ``gymnasium.make`` builds an
env: the FORTE variants and plain DWA (``policies``), the goal-seeking controller, the
baselines (SCOPE family, HEIGHT-style agent) and the privileged references. The benchmark
(``forte-gym eval-nav``), ``demo`` and ``nav-report`` read it.

A method is a :class:`MethodSpec`: ``make(**options)`` returns an object with SB3's
``predict(observation, state=None, episode_start=None, deterministic=True)`` (batched dict
observations, as :class:`policies.FortePolicy`); when it has ``attach_env(env)`` that is
called once per episode before the first reset. Optional attributes the benchmark reads:
``timings`` (list of per-cycle dicts of seconds with the keys of ``STAGES``; methods without
leave the compute columns blank), ``draw_overlay(frame, world_to_px)`` (drawn into clips),
``predictor_name`` and a dataclass ``config`` (recorded in the run's config.json).

Where methods come from (loaded once, in this order; a name may be registered only once):

1. the methods of this package (``policies.methods.METHODS``: the FORTE variants, plain DWA and the
   goal-seeking controller);
2. the ``forte_gym.methods`` entry-point group of installed packages: each entry point
   loads a mapping name -> :class:`MethodSpec` or a dict of its fields without ``name``
   (``{"make": ..., "description": ..., "local_planner": "DWA"}``), or a function returning
   one. This package's own ``setup.py`` declares ``baselines = baselines.nav_methods:NAV_METHODS``
   (the core never imports ``baselines`` by name);
3. :func:`register_method` at run time (a script or a test).

``make`` must be picklable (a module-level function or a ``functools.partial`` of one):
episodes run in worker processes or Ray tasks, which receive the spec itself.

A new method is one file and one registry line, e.g. ``my_pkg/methods.py``::

    def make_my_planner(**options):               # heavy imports inside
        from my_pkg.planner import MyPlanner
        return MyPlanner(**options)                # predict(), optionally attach_env(), timings

    NAV_METHODS = {"my-planner": {"make": make_my_planner, "description": "...",
                                  "local_planner": "--"}}

with ``entry_points={"forte_gym.methods": ["my_pkg = my_pkg.methods:NAV_METHODS"]}`` in
its ``setup.py`` (or ``register_method(MethodSpec("my-planner", make_my_planner))`` in a
script); then ``make_policy("my-planner")`` and ``forte-gym eval-nav --methods my-planner``
run it.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

from policies.method_spec import MethodSpec

__all__ = ["MethodSpec", "register_method", "available_methods", "get_method", "make_policy",
           "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "forte_gym.methods"


_REGISTRY: dict[str, MethodSpec] = {}
_LOADED = False


def register_method(method: MethodSpec) -> MethodSpec:
    """Add ``method`` to the registry; a name already taken raises ``ValueError``."""
    _load()
    _add(method)
    return method


def available_methods() -> dict[str, MethodSpec]:
    """Every registered method by name (a copy)."""
    _load()
    return dict(_REGISTRY)


def get_method(name: str) -> MethodSpec:
    """The method called ``name``; ``KeyError`` listing the valid names otherwise."""
    methods = available_methods()
    if name not in methods:
        raise KeyError(f"unknown method {name!r}; valid methods: {', '.join(sorted(methods))}")
    return methods[name]


def make_policy(name: str, **options: Any) -> Any:
    """Build the registered method ``name`` with its factory's keyword ``options``.

    For the FORTE variants the options are :class:`policies.forte.ForteConfig` fields (strict:
    a misspelt key raises ``ConfigError``) plus ``robot`` / ``sensor`` / ``dt`` (default: from
    the env given to ``attach_env``); for the baselines, their factories' own options.
    """
    return get_method(name).make(**options)


def _add(method: MethodSpec) -> None:
    if method.name in _REGISTRY:
        raise ValueError(f"navigation method {method.name!r} is registered twice")
    _REGISTRY[method.name] = method


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    _LOADED = True
    from policies.methods import METHODS

    for m in METHODS:
        _add(m)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        table = ep.load()
        for m in _from_table(table() if callable(table) else table, f"entry point {ep.name!r} ({ep.value})"):
            _add(m)


def _from_table(table: Mapping[str, Any], source: str) -> list[MethodSpec]:
    """MethodSpecs from a mapping of name -> MethodSpec or dict of MethodSpec fields."""
    out = []
    for name, spec in table.items():
        if isinstance(spec, MethodSpec):
            if spec.name != name:
                raise ValueError(f"{source}: key {name!r} holds MethodSpec {spec.name!r}")
            out.append(spec)
            continue
        fields = {f.name for f in dataclasses.fields(MethodSpec)} - {"name"}
        unknown = set(spec) - fields
        if unknown or "make" not in spec:
            raise ValueError(f"{source}: method {name!r} has unknown keys {sorted(unknown)} or no 'make'; "
                             f"valid keys: {sorted(fields)}")
        out.append(MethodSpec(name=name, **spec))
    return out
