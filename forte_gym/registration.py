"""The registration table: every env id and its entry point (a string, so ``import
forte_gym`` stays light).

Adding a scenario is its class in ``envs/`` (the scene, its routes and its ``time_limit``)
plus one row here, and its picture (``forte-gym render-scenarios``). The env truncates itself
at its scenario's time limit (``info["outcome"] == "timeout"``), so the limit is stated once,
in the scenario; ``gymnasium.make(id, max_episode_steps=N)`` adds gymnasium's ``TimeLimit``
on top, as for any env. A probe measures one mechanism: it is registered but kept out of
``ENV_IDS``, the set that ``collect``'s dataset and the HEIGHT training mix are made from.
"""
from __future__ import annotations

import gymnasium as gym

# id -> (entry point, probe)
_TABLE: dict[str, tuple[str, bool]] = {
    "ForteCorridor-v0": ("envs.corridor:ForteCorridorEnv", False),
    "ForteCrowdedCorridor-v0": ("envs.corridor:ForteCrowdedCorridorEnv", False),
    "ForteScenario1-v0": ("envs.scenarios:ForteScenario1Env", False),
    "ForteScenario2-v0": ("envs.scenarios:ForteScenario2Env", False),
    "ForteScenario3-v0": ("envs.scenarios:ForteScenario3Env", False),
    "ForteScenario4-v0": ("envs.scenarios:ForteScenario4Env", False),
    "ForteScenario5-v0": ("envs.scenarios:ForteScenario5Env", False),
    "ForteScenario6-v0": ("envs.scenarios:ForteScenario6Env", False),
    # not one of the paper's scenarios: the two-lane probes of the directivity cost
    "ForteDirectivityProbe-v0": ("envs.scenarios:ForteDirectivityProbeEnv", True),
    "ForteDirectivityProbeFast-v0": ("envs.scenarios:ForteDirectivityProbeFastEnv", True),
}

ENV_IDS: tuple[str, ...] = tuple(e for e, (_, probe) in _TABLE.items() if not probe)
PROBE_ENV_IDS: tuple[str, ...] = tuple(e for e, (_, probe) in _TABLE.items() if probe)


def register_envs() -> None:
    """Register every Forte env with gymnasium (idempotent)."""
    for env_id, (entry_point, _) in _TABLE.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point)
