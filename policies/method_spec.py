"""``MethodSpec``: what the method registry (:mod:`policies.registry`) holds of one method."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["MethodSpec"]


@dataclass(frozen=True)
class MethodSpec:
    """One navigation method.

    Attributes:
        name: the registry name (``make_policy``'s name, the ``--methods`` token and the
            ``method`` column).
        make: ``make(**options) -> policy`` (see the module docstring).
        description: one line for listings and the table's legend.
        local_planner: the paper's "Local Planner" column (``"DWA"``, ``"TEB-like"``, ``"--"``).
        uses_predictor: ``--predictor P`` reaches it as ``make(predictor=P)``.
        accepts_overrides: ``--overrides`` (ForteConfig fields) reach it as keyword options.
        privileged: it reads the simulator's true state (an upper bound, never a baseline).
    """

    name: str
    make: Callable[..., Any]
    description: str = ""
    local_planner: str = "--"
    uses_predictor: bool = False
    accepts_overrides: bool = False
    privileged: bool = False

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
