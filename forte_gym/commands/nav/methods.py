"""The method registry of the navigation benchmark: a name -> how to build its policy.

A method is a :class:`NavMethod`: ``make(**options)`` returns an object with SB3's
``predict(observation, state=None, episode_start=None, deterministic=True)`` (batched dict
observations, as :class:`policies.FortePolicy`); when it has ``attach_env(env)`` that is
called once per episode before the first reset. Optional attributes the benchmark reads:
``timings`` (list of per-cycle dicts of seconds with the keys of ``STAGE_KEYS``; methods
without leave the compute columns blank), ``draw_overlay(frame, world_to_px)`` (drawn into
clips), ``predictor_name`` and a dataclass ``config`` (recorded in the run's config.json).

Where methods come from (loaded once, in this order; a later name may not repeat an earlier):

1. every entry of ``policies.POLICIES`` (the FORTE variants and ``dwa-plain``);
2. the hook module ``baselines.nav_methods``, when it exists: its ``NAV_METHODS`` mapping of
   name -> :class:`NavMethod` or a dict of NavMethod's fields without ``name``
   (``{"make": ..., "description": ..., "local_planner": "DWA"}``) -- a plain dict keeps
   ``baselines`` free of imports from the command layer; keep that module light (import
   heavy things inside ``make``);
3. the ``forte_gym.nav_methods`` entry-point group of installed packages: each entry point
   loads such a mapping (or a function returning one);
4. :func:`register_method` at run time (a script or a test).

``make`` must be picklable (a module-level function or a ``functools.partial`` of one):
episodes run in worker processes or Ray tasks, which receive the method itself.

A baseline plugs in without touching eval-nav, e.g. ``baselines/nav_methods.py``::

    from functools import partial

    def _make_scope(variant, **options):          # heavy imports inside
        from baselines.scope import ScopePipeline
        return ScopePipeline(variant, **options)   # predict(), attach_env(), timings

    NAV_METHODS = {
        "scope": {"make": partial(_make_scope, "scope"), "description": "SCOPE -> A* -> DWA",
                  "local_planner": "DWA"},
    }

and ``forte-gym eval-nav --methods scope,forte-dwa`` runs it.
"""
from __future__ import annotations

import dataclasses
import functools
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

__all__ = ["NavMethod", "register_method", "available_methods", "get_method", "ENTRY_POINT_GROUP",
           "BASELINES_HOOK"]

ENTRY_POINT_GROUP = "forte_gym.nav_methods"
BASELINES_HOOK = "baselines.nav_methods"


@dataclass(frozen=True)
class NavMethod:
    """One benchmark method.

    Attributes:
        name: the registry name (the ``--methods`` token and the ``method`` column).
        make: ``make(**options) -> policy`` (see the module docstring).
        description: one line for ``--help``-style listings and the table's legend.
        local_planner: the paper's "Local Planner" column (``"DWA"``, ``"TEB-like"``, ``"--"``).
        uses_predictor: ``--predictor P`` reaches it as ``make(predictor=P)``.
        accepts_overrides: ``--overrides`` (ForteConfig fields) reach it as keyword options.
    """

    name: str
    make: Callable[..., Any]
    description: str = ""
    local_planner: str = "--"
    uses_predictor: bool = False
    accepts_overrides: bool = False

    def options(self, predictor: str | None, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The ``make`` keyword options of this method under the command's global options."""
        kw = dict(overrides) if self.accepts_overrides else {}
        if predictor is not None and self.uses_predictor:
            kw["predictor"] = predictor
        return kw

    def describe(self, policy: Any, options: Mapping[str, Any]) -> dict[str, Any]:
        """What config.json records of one built policy: its options, predictor and config."""
        cfg = getattr(policy, "config", None)
        return {"overrides": dict(options), "predictor": getattr(policy, "predictor_name", None),
                "config": dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else None}


_REGISTRY: dict[str, NavMethod] = {}
_LOADED = False


def register_method(method: NavMethod) -> NavMethod:
    """Add ``method`` to the registry; a name already taken raises ``ValueError``."""
    _load()
    _add(method)
    return method


def available_methods() -> dict[str, NavMethod]:
    """Every registered method by name (a copy)."""
    _load()
    return dict(_REGISTRY)


def get_method(name: str) -> NavMethod:
    """The method called ``name``; ``KeyError`` listing the valid names otherwise."""
    methods = available_methods()
    if name not in methods:
        raise KeyError(f"unknown method {name!r}; valid methods: {', '.join(sorted(methods))}")
    return methods[name]


def _add(method: NavMethod) -> None:
    if method.name in _REGISTRY:
        raise ValueError(f"navigation method {method.name!r} is registered twice")
    _REGISTRY[method.name] = method


def _load() -> None:
    global _LOADED
    if _LOADED:
        return
    _LOADED = True
    for m in _policy_methods():
        _add(m)
    for source, table in _hook_tables():
        for m in _from_table(table, source):
            _add(m)


def _policy_methods() -> list[NavMethod]:
    """The entries of ``policies.POLICIES`` (FORTE variants and dwa-plain)."""
    from policies import POLICIES, make_policy

    out = []
    for name, (description, kwargs) in POLICIES.items():
        out.append(NavMethod(
            name=name, make=functools.partial(make_policy, name), description=description,
            local_planner={"teb": "TEB-like", "mppi": "MPPI"}.get(kwargs.get("local_planner"), "DWA"),
            uses_predictor=kwargs.get("predictor") != "none", accepts_overrides=True))
    return out


def _hook_tables() -> list[tuple[str, Any]]:
    """(source, mapping) from the baselines hook module and the entry-point group."""
    tables = []
    try:
        hook = importlib.import_module(BASELINES_HOOK)
    except ModuleNotFoundError as exc:
        if exc.name not in (BASELINES_HOOK, BASELINES_HOOK.split(".")[0]):
            raise  # the hook exists but imports something missing: say so
    else:
        tables.append((BASELINES_HOOK, getattr(hook, "NAV_METHODS", {})))
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        table = ep.load()
        tables.append((f"entry point {ep.name!r} ({ep.value})", table() if callable(table) else table))
    return tables


def _from_table(table: Mapping[str, Any], source: str) -> list[NavMethod]:
    """NavMethods from a hook's mapping of name -> NavMethod or dict of NavMethod fields."""
    out = []
    for name, spec in table.items():
        if isinstance(spec, NavMethod):
            if spec.name != name:
                raise ValueError(f"{source}: key {name!r} holds NavMethod {spec.name!r}")
            out.append(spec)
            continue
        fields = {f.name for f in dataclasses.fields(NavMethod)} - {"name"}
        unknown = set(spec) - fields
        if unknown or "make" not in spec:
            raise ValueError(f"{source}: method {name!r} has unknown keys {sorted(unknown)} or no 'make'; "
                             f"valid keys: {sorted(fields)}")
        out.append(NavMethod(name=name, **spec))
    return out
