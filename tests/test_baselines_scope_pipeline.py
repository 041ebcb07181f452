"""The SCOPE navigation pipeline: predictor -> A* -> DWA on the shared planner code."""
from __future__ import annotations

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401
from baselines.scope_pipeline import make_scope_pipeline
from forte_gym.mapping.grid import DEFAULT_GRID
from forte_gym.planning.protocol import PlanContext
from forte_gym.planning.registry import AStarGuidance, DWALocal


def test_astar_path_avoids_a_cell_the_flattened_prediction_marks():
    g = DEFAULT_GRID
    policy = make_scope_pipeline("copy-last", n_samples=1, horizon=10)
    st = policy._states[0]
    assert isinstance(st.guidance, AStarGuidance) and isinstance(st.local, DWALocal)
    o_t = np.zeros((g.size, g.size))
    forecast = np.zeros((10, g.size, g.size))
    # a pedestrian predicted at (2.0, 0.0) m at step 7 only: o_t is empty on the straight line
    c = g.cell_centers()
    forecast[6] = np.hypot(c[..., 0] - 2.0, c[..., 1]) < 0.3
    goal = np.array([4.0, 0.0])
    ctx = PlanContext(o_t=o_t, forecast=forecast, goal=goal, v=0.3, omega=0.0)
    path = st.guidance.plan(ctx).path
    d = np.hypot(path[:, 0] - 2.0, path[:, 1]).min()
    assert d >= 0.3 + 0.18 - 0.1  # clear of the predicted cells by the robot radius (one cell of slack)
    free = st.guidance.plan(PlanContext(o_t=o_t, forecast=np.zeros_like(forecast), goal=goal, v=0.3, omega=0.0)).path
    assert np.abs(free[:, 1]).max() < 0.11  # without the prediction: straight to the goal


def test_pipeline_drives_an_env_with_the_configured_horizon():
    env = gym.make("ForteCorridor-v0")
    policy = make_scope_pipeline("copy-last", n_samples=1, horizon=6).attach_env(env)
    assert policy.config.tau == 6 and policy.config.guidance == "astar" and policy.config.risk_speed_span is None
    obs, _ = env.reset(seed=0)
    for k in range(5):
        a, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        obs, *_ = env.step(a)
    rec = policy.last_records[0]
    assert rec.forecast.shape == (6, 64, 64) and rec.local.v >= 0.0


def test_baselines_are_in_the_benchmark_registry():
    from policies import available_methods

    names = set(available_methods())
    assert {"scope", "scope++", "so-scope", "so-scope-6", "scope-6", "scope++-6"} <= names


def test_realtime_scope_rows_forecast_every_six_cycles_in_bf16_where_the_cpu_has_it(monkeypatch):
    import torch

    import forte_gym.threads
    from baselines.scope_pipeline import realtime_dtype
    from policies import available_methods, make_policy

    native = forte_gym.threads.cpu_bf16_supported()
    methods = available_methods()
    for name in ("scope-rt", "scope++-rt", "so-scope-rt"):
        policy = methods[name].make()
        cfg = policy.config
        assert (cfg.forecast_every, cfg.tau, cfg.n_samples, cfg.guidance) == (6, 6, 1, "astar")
        want = "bfloat16" if native else "float32"
        assert cfg.predictor_kwargs["dtype"] == want
        assert policy._new_predictor().dtype == getattr(torch, want)
    # "auto" follows the CPU; an explicit dtype is kept
    for has_bf16, want in ((True, "bfloat16"), (False, "float32")):
        monkeypatch.setattr(forte_gym.threads, "cpu_bf16_supported", lambda v=has_bf16: v)
        assert realtime_dtype("auto") == want and realtime_dtype("float32") == "float32"
    assert make_policy("scope-rt", dtype="bfloat16").config.predictor_kwargs["dtype"] == "bfloat16"
