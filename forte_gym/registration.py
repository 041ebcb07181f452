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

# probes measure one mechanism; they are registered but kept out of ENV_IDS, the set that
# `collect`'s dataset and the HEIGHT training mix are made from (so those stay as they were)
PROBE_ENV_IDS: tuple[str, ...] = ("ForteDirectivityProbe-v0", "ForteDirectivityProbeFast-v0")
ENV_IDS: tuple[str, ...] = tuple(e for e in _TABLE if e not in PROBE_ENV_IDS)


def register_envs() -> None:
    """Register every Forte env with gymnasium (idempotent)."""
    for env_id, (entry_point, time_limit) in _TABLE.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=int(round(time_limit / DT)))
