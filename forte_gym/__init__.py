"""forte-gym: FORTE crowd navigation on pymunk Gymnasium environments.

``import forte_gym`` registers the environments (ForteCorridor-v0, ForteCrowdedCorridor-v0,
ForteScenario1-v0 ... ForteScenario6-v0) by entry-point strings, so it stays light.
"""
from __future__ import annotations

__version__ = "0.3.0"

from forte_gym.registration import ENV_IDS, register_envs

register_envs()

__all__ = ["ENV_IDS", "register_envs", "__version__"]
