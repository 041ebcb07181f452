"""forte-gym: FORTE crowd navigation on pymunk Gymnasium environments.

``import forte_gym`` registers the environments (ForteCorridor-v0, ForteCrowdedCorridor-v0,
ForteScenario1-v0 ... ForteScenario6-v0) by entry-point strings, so it stays light.
"""
from __future__ import annotations

__version__ = "0.1.0"

try:
    from forte_gym.registration import register_envs
except ModuleNotFoundError:  # pragma: no cover - during bootstrap only
    register_envs = None
else:
    register_envs()
