"""Every navigation method behind one registry: ``make_policy(name, **options)``.

``make_policy`` builds any registered method (:mod:`policies.registry`): the FORTE variants
and plain DWA defined here, the goal-seeking controller, and what installed packages register
through the ``forte_gym.methods`` entry-point group (the SCOPE family and the HEIGHT-style
agent of ``baselines``). Every method has SB3's ``predict()``.

For the FORTE variants the options are :class:`policies.forte.ForteConfig` fields (strict: a
misspelt key raises ``ConfigError``). Planner namespaces are merged into the variant's own,
given as ``planners={"tsr": {...}}`` or as a planner name, so
``make_policy("forte-no-dir", predictor="oracle", tsr={"eta": 2.0})`` keeps ``w_dir = 0``; a
nested namespace merges the same way (``dwa={"forecast": {"margin": 0.2}}`` keeps FORTE's
``beyond_horizon``).
"""
from __future__ import annotations

from policies.forte import STAGES, ForteConfig, FortePolicy, StepRecord
from policies.methods import FORTE_VARIANTS, METHODS, make_forte
from policies.registry import (
    MethodSpec,
    available_methods,
    get_method,
    make_policy,
    register_method,
)

__all__ = ["make_policy", "register_method", "available_methods", "get_method", "MethodSpec", "METHODS",
           "FORTE_VARIANTS", "make_forte", "ForteConfig", "FortePolicy", "StepRecord", "STAGES"]
