"""The methods this package registers: the FORTE variants (paper Table I's FORTE rows and the
space-time local planners), plain DWA, the goal-seeking controller and the privileged planner.

:mod:`policies.registry` loads ``METHODS`` first, then the entry points of installed packages.
"""
from __future__ import annotations

from functools import partial
from typing import Any

from forte_gym.config import ConfigError
from forte_gym.spec import RobotSpec, SensorSpec
from policies.forte import FORTE_PLANNERS, FORTE_TSR, ForteConfig, FortePolicy
from policies.method_spec import MethodSpec
from policies.privileged import make_privileged

__all__ = ["FORTE_VARIANTS", "METHODS", "make_forte"]

# name -> (description, ForteConfig kwargs). A variant's planner namespace replaces the default
# one of that planner (FORTE_PLANNERS): plain DWA runs DWA's own defaults, not FORTE's DWA
# settings; make_policy's options then merge into the variant's namespaces.
FORTE_VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "forte-dwa": ("FORTE (DWA): forecast -> TSR -> DWA", {}),
    "forte-teb": ("FORTE (TEB): forecast -> TSR -> TEB-like", {"local_planner": "teb"}),
    "forte-mppi": ("FORTE (MPPI): forecast -> TSR -> MPPI", {"local_planner": "mppi"}),
    "forte-lattice": ("FORTE (ST-lattice): forecast -> TSR -> space-time lattice search",
                      {"local_planner": "lattice"}),
    "forte-no-tsr": ("FORTE w/o TSR planner: A* on the flattened forecast -> DWA", {"guidance": "astar"}),
    "forte-no-dir": ("FORTE w/o directivity cost (w_dir = 0)", {"planners": {"tsr": {**FORTE_TSR, "w_dir": 0.0}}}),
    "forte-oracle": ("FORTE (DWA) with oracle prediction (privileged upper bound)", {"predictor": "oracle"}),
    "dwa-plain": ("plain DWA reference: straight line to the goal, DWA on o_t only",
                  {"predictor": "none", "guidance": "straight", "planners": {"dwa": {"use_forecast": False}}}),
}


def _merge_planners(*layers: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for name, overrides in layer.items():
            if not isinstance(overrides, dict):
                raise ConfigError(f"planners[{name!r}] must be a dict of overrides, got {overrides!r}")
            merged = dict(out.get(name, {}))
            for k, v in overrides.items():  # a nested namespace (a local planner's forecast) merges key by key
                merged[k] = {**merged[k], **v} if isinstance(v, dict) and isinstance(merged.get(k), dict) else v
            out[name] = merged
    return out


def make_forte(variant: str, robot: RobotSpec | None = None, sensor: SensorSpec | None = None,
               dt: float | None = None, **overrides: Any) -> FortePolicy:
    """FORTE variant ``variant`` (see ``FORTE_VARIANTS``) with ``ForteConfig`` ``overrides``
    (planner namespaces merged, see the module docstring); ``robot``, ``sensor`` and ``dt`` go
    to :class:`FortePolicy` (default: from the env it is attached to)."""
    from forte_gym.planning.registry import planner_names

    kwargs = dict(FORTE_VARIANTS[variant][1])
    given = dict(overrides)
    names = planner_names()
    by_name = {k: given.pop(k) for k in list(given) if k in names and k not in ForteConfig.__dataclass_fields__}
    variant_planners = {**FORTE_PLANNERS, **kwargs.get("planners", {})}  # a variant's namespace replaces
    kwargs["planners"] = _merge_planners(variant_planners, given.pop("planners", {}), by_name)
    kwargs.update(given)
    try:
        cfg = ForteConfig.from_kwargs(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"make_policy({variant!r}): {exc}") from exc
    return FortePolicy(cfg, name=variant, robot=robot, sensor=sensor, dt=dt)


def _make_goal_seeking(**options: Any):
    from forte_gym.sim.controllers import GoalSeekingController

    return GoalSeekingController(**options)


def _forte_method(name: str, description: str, kwargs: dict[str, Any]) -> MethodSpec:
    from forte_gym.planning.registry import local_planner_label

    return MethodSpec(name=name, make=partial(make_forte, name), description=description,
                      local_planner=local_planner_label(kwargs.get("local_planner", "dwa")),
                      uses_predictor=kwargs.get("predictor") != "none", accepts_overrides=True,
                      privileged=kwargs.get("predictor") == "oracle")


# the methods this package registers (policies.registry loads them first)
METHODS: tuple[MethodSpec, ...] = (
    *(_forte_method(name, d, kw) for name, (d, kw) in FORTE_VARIANTS.items()),
    MethodSpec("goal-seeking", _make_goal_seeking, "goal-seeking controller: head to the goal, brake and turn "
               "away from a close frontal sector (forte_gym.sim.controllers)"),
    MethodSpec("privileged", make_privileged, "privileged upper bound (never a baseline): kinodynamic search over the "
               "true crowd future, replayed open loop (policies.privileged)", local_planner="--",
               privileged=True),  # its options are PrivilegedConfig's, not eval-nav's --overrides
)
