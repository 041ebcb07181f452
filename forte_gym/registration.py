"""The registration table: every env id, its entry point (a string, so ``import forte_gym``
stays light) and its time limit."""
from __future__ import annotations

import gymnasium as gym

from forte_gym.spec import CONTROL_DT as DT  # s per env step

# id -> (entry point, time limit in s); time limits match the scenarios' defaults
_TABLE: dict[str, tuple[str, float]] = {
    "ForteCorridor-v0": ("envs.corridor:ForteCorridorEnv", 60.0),
    "ForteCrowdedCorridor-v0": ("envs.corridor:ForteCrowdedCorridorEnv", 60.0),
    "ForteScenario1-v0": ("envs.scenarios:ForteScenario1Env", 70.0),
    "ForteScenario2-v0": ("envs.scenarios:ForteScenario2Env", 60.0),
    "ForteScenario3-v0": ("envs.scenarios:ForteScenario3Env", 70.0),
    "ForteScenario4-v0": ("envs.scenarios:ForteScenario4Env", 60.0),
    "ForteScenario5-v0": ("envs.scenarios:ForteScenario5Env", 100.0),
    "ForteScenario6-v0": ("envs.scenarios:ForteScenario6Env", 80.0),
    # not one of the paper's scenarios: the two-lane probe of the directivity cost (issue 14)
    "ForteDirectivityProbe-v0": ("envs.scenarios:ForteDirectivityProbeEnv", 60.0),
    "ForteDirectivityProbeFast-v0": ("envs.scenarios:ForteDirectivityProbeFastEnv", 60.0),
}

ENV_IDS: tuple[str, ...] = tuple(_TABLE)


def register_envs() -> None:
    """Register every Forte env with gymnasium (idempotent)."""
    for env_id, (entry_point, time_limit) in _TABLE.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=int(round(time_limit / DT)))
