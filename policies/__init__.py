"""Planner-as-policy: FORTE and its named variants, all with SB3's ``predict()``.

``make_policy(name, **overrides)`` builds a named variant; ``overrides`` are
:class:`policies.forte.ForteConfig` fields (strict: a misspelt key raises ``ConfigError``).
Planner dicts (``tsr``, ``dwa``, ``teb``, ``astar``) are merged into the variant's own, so
``make_policy("forte-no-dir", predictor="oracle", tsr={"eta": 2.0})`` keeps ``w_dir = 0``.
"""
from __future__ import annotations

from typing import Any

from forte_gym.config import ConfigError
from forte_gym.spec import RobotSpec, SensorSpec
from policies.forte import FORTE_TSR, STAGES, ForteConfig, FortePolicy, StepRecord

__all__ = ["make_policy", "POLICIES", "ForteConfig", "FortePolicy", "StepRecord", "STAGES"]

_PLANNER_DICTS = ("tsr", "dwa", "teb", "mppi", "astar", "predictor_kwargs")

# name -> (description, ForteConfig kwargs)
POLICIES: dict[str, tuple[str, dict[str, Any]]] = {
    "forte-dwa": ("FORTE (DWA): forecast -> TSR -> DWA", {}),
    "forte-teb": ("FORTE (TEB): forecast -> TSR -> TEB-like", {"local_planner": "teb"}),
    "forte-mppi": ("FORTE (MPPI): forecast -> TSR -> MPPI", {"local_planner": "mppi"}),
    "forte-no-tsr": ("FORTE w/o TSR planner: A* on the flattened forecast -> DWA", {"guidance": "astar"}),
    "forte-no-dir": ("FORTE w/o directivity cost (w_dir = 0)", {"tsr": {**FORTE_TSR, "w_dir": 0.0}}),
    "forte-oracle": ("FORTE (DWA) with oracle prediction (privileged upper bound)", {"predictor": "oracle"}),
    "dwa-plain": ("plain DWA reference: straight line to the goal, DWA on o_t only",
                  {"predictor": "none", "guidance": "straight", "dwa": {"use_forecast": False}}),
}


def make_policy(name: str, robot: RobotSpec | None = None, sensor: SensorSpec | None = None,
                dt: float | None = None, **overrides: Any) -> FortePolicy:
    """Build the named variant (see ``POLICIES``) with ``ForteConfig`` overrides; ``robot``,
    ``sensor`` and ``dt`` go to :class:`FortePolicy` (default: from the env it is attached to)."""
    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; available: {sorted(POLICIES)}")
    kwargs = {k: (dict(v) if isinstance(v, dict) else v) for k, v in POLICIES[name][1].items()}
    for k, v in overrides.items():
        if k in _PLANNER_DICTS and isinstance(v, dict):
            kwargs[k] = {**ForteConfig.__dataclass_fields__[k].default_factory(), **kwargs.get(k, {}), **v}
        else:
            kwargs[k] = v
    try:
        cfg = ForteConfig.from_kwargs(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"make_policy({name!r}): {exc}") from exc
    return FortePolicy(cfg, name=name, robot=robot, sensor=sensor, dt=dt)
