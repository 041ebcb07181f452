"""ForteConfig.forecast_every: a forecast every k control cycles, aged in between (the rate a
slow predictor runs at on this CPU)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.config import ConfigError
from forte_gym.prediction.base import Forecast
from policies import make_policy
from policies.forte import ForteConfig, aged_forecast


def test_aged_forecast_drops_the_elapsed_layers_and_holds_the_last():
    probs = np.stack([np.full((4, 4), k, np.float32) for k in range(1, 7)])  # layer k-1 holds k
    frames = np.array([[k, 0.0, 0.0] for k in range(1, 7)])
    fc = Forecast(probs=probs, frames=frames)
    p0, f0 = aged_forecast(fc, 0)
    assert p0 is probs and f0 is frames
    p, f = aged_forecast(fc, 2)
    # now (2 cycles later) layer 1 is the instant fc called layer 3, in fc's frame of that layer
    assert [float(x) for x in p[:, 0, 0]] == [3, 4, 5, 6, 6, 6]
    assert [float(x) for x in f[:, 0]] == [3, 4, 5, 6, 6, 6]
    assert [float(x) for x in aged_forecast(fc, 9)[0][:, 0, 0]] == [6] * 6


def test_the_predictor_runs_every_k_cycles_only():
    env = gym.make("ForteScenario6-v0")
    obs, _ = env.reset(seed=0)
    policy = make_policy("forte-dwa", predictor="cv-track", forecast_every=3)
    calls = []
    action, _ = policy.predict(obs)  # cycle 0 builds the state and forecasts
    st = policy._state(0)
    made = st.predictor.forecast

    def counting(*a, **k):
        calls.append(st.forecast_age)
        return made(*a, **k)

    st.predictor.forecast = counting
    ages = []
    for _ in range(6):  # cycles 1..6: new forecasts at 3 and 6
        obs, *_ = env.step(action)
        action, _ = policy.predict(obs)
        ages.append(st.forecast_age)
    assert calls == [3, 3]
    assert ages == [2, 3, 1, 2, 3, 1]  # the age after each cycle (the cycle read age - 1)
    assert policy.last_records[0].forecast.shape[0] == policy.config.tau


def test_forecast_every_is_validated():
    with pytest.raises(ConfigError, match="forecast_every"):
        ForteConfig(forecast_every=0)
    with pytest.raises(ConfigError, match="forecast_every"):
        ForteConfig(forecast_every=2.5)
