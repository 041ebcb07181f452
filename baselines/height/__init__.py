"""A HEIGHT-style DRL baseline (Liu et al., "HEIGHT: Heterogeneous Interaction Graph Transformer
for Robot Navigation in Crowded and Constrained Environments"; Shuijing725/CrowdNav_HEIGHT)
trained with stable-baselines3 PPO (feed-forward) or sb3-contrib RecurrentPPO (an LSTM of 128,
HEIGHT's GRU) on the Forte scenarios.

- ``observation``: HEIGHT's robot node, detected humans and human-free obstacle scan;
- ``actions``: HEIGHT's 9 velocity increments (or the continuous box);
- ``reward``: HEIGHT's reward terms;
- ``network``: HEIGHT's LiDAR CNN, human-human and robot-human attention as an SB3 extractor;
- ``scenarios``: the randomized scenario mix it trains on and the held-out evaluation episodes;
- ``train``: (Recurrent)PPO with HEIGHT's hyperparameters scaled to the machine (``forte-gym train-height``);
- ``policy``: :class:`HeightPolicy` / :func:`make_height`, the shipped agent with SB3's ``predict()``.
"""
from __future__ import annotations

from baselines.height.actions import INCREMENTS, HeightIncrementActions, integrate_increment
from baselines.height.network import HeightExtractor
from baselines.height.observation import HeightObsConfig, HeightObservation, height_observation
from baselines.height.policy import (
    DEFAULT_WEIGHTS,
    HeightConfig,
    HeightPolicy,
    make_height,
    wrap_height_env,
)
from baselines.height.reward import HeightReward, HeightRewardParams, height_reward_terms
from baselines.height.scenarios import ScenarioMix

__all__ = [
    "INCREMENTS", "HeightIncrementActions", "integrate_increment", "HeightExtractor", "HeightObsConfig",
    "HeightObservation", "height_observation", "DEFAULT_WEIGHTS", "HeightConfig", "HeightPolicy", "make_height",
    "wrap_height_env", "HeightReward", "HeightRewardParams", "height_reward_terms", "ScenarioMix",
]
