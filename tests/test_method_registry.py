"""One registry of methods (policies.registry), plugin-owned parameters and one horizon.

Known answers: every name eval-nav lists is built by ``make_policy`` and steps an env; a
planner registered at run time is configured through its own namespace; a predictor's own
horizon shorter than the planners' is refused at construction (or held, when asked); the
policy hands a predictor exactly what its registry entry consumes.
"""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.config import ConfigError
from forte_gym.planning import registry as planning_registry
from forte_gym.planning.protocol import LocalCommand
from forte_gym.prediction.base import Forecast, available_predictors, consumed_kwargs
from policies import available_methods, get_method, make_policy
from policies.forte import fit_horizon

# the SCOPE rows at the paper's N_s = 8 over 10 steps take ~10 s per forecast on one core, and
# the -rt rows 0.6-1.9 s (bfloat16 where the CPU has it, else float32): their step is in the
# slow suite; every
# method is built in the default one, and every other method steps there
HEAVY = {"scope", "scope++", "scope-rt", "scope++-rt", "so-scope-rt"}


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    yield


def test_every_registered_method_is_listed_with_the_baselines_and_privileged_marked():
    methods = available_methods()
    for name in ("forte-dwa", "forte-teb", "dwa-plain", "goal-seeking", "height", "scope", "scope-rt", "so-scope"):
        assert name in methods
    assert methods["forte-oracle"].privileged and methods["scope-pipeline-oracle"].privileged
    assert not methods["forte-dwa"].privileged and not methods["height"].privileged
    assert methods["forte-teb"].local_planner == "TEB-like" and methods["forte-dwa"].local_planner == "DWA"
    with pytest.raises(KeyError, match="valid methods"):
        get_method("no-such-method")


def _step_once(name: str) -> np.ndarray:
    env = gym.make("ForteScenario1-v0")
    policy = make_policy(name)
    if hasattr(policy, "attach_env"):
        policy.attach_env(env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict({k: v[None] for k, v in obs.items()}, episode_start=np.array([True]),
                               deterministic=True)
    action = np.asarray(action, dtype=np.float32).reshape(-1)
    env.step(action)
    env.close()
    return action


@pytest.mark.parametrize("name", sorted(available_methods()))
def test_make_policy_builds_every_listed_method(name):
    policy = make_policy(name)
    assert hasattr(policy, "predict")


@pytest.mark.parametrize("name", sorted(set(available_methods()) - HEAVY))
def test_make_policy_builds_every_method_and_it_steps(name):
    action = _step_once(name)
    assert action.shape == (2,) and np.all(np.isfinite(action))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(HEAVY))
def test_make_policy_builds_the_heavy_scope_rows_and_they_step(name):  # 1-10 min each
    action = _step_once(name)
    assert action.shape == (2,) and np.all(np.isfinite(action))


def test_demo_runs_a_baseline_by_name(capsys):
    from forte_gym.cli import main

    assert main(["demo", "--policy", "height", "--episodes", "1", "--gif", ""]) == 0
    out = capsys.readouterr().out
    assert "height" in out and "success rate:" in out


def test_demo_hands_its_overrides_to_the_method():
    from forte_gym.cli import main

    with pytest.raises(ConfigError, match="sample_bse"):  # strict ForteConfig keys, as eval-nav's
        main(["demo", "--predictor", "copy-last", "--overrides", '{"sample_bse": true}', "--episodes", "1", "--gif", ""])
    with pytest.raises(SystemExit, match="JSON object"):
        main(["demo", "--overrides", "[1]", "--episodes", "1", "--gif", ""])


# -- plugins own their parameters -------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class HoldParams:
    """A custom local planner's own parameters (``v_max`` comes from the robot)."""

    speed_fraction: float = 0.5
    v_max: float = 0.5


class HoldSpeedLocal:
    """Drives straight at a fixed fraction of v_max: its command shows its parameters."""

    def __init__(self, params: HoldParams, risk_speed_span=None) -> None:
        self.params = params

    def reset(self) -> None:
        pass

    def plan(self, ctx, guidance) -> LocalCommand:
        return LocalCommand(self.params.speed_fraction * self.params.v_max, 0.0, None)


@pytest.fixture
def hold_planner(monkeypatch):
    monkeypatch.setattr(planning_registry, "LOCAL_PLANNERS", dict(planning_registry.LOCAL_PLANNERS))
    planning_registry.register_local("hold", HoldParams, HoldSpeedLocal, label="hold")
    yield


def test_a_registered_planner_is_configured_through_its_own_namespace(hold_planner):
    obs = {"scan": np.full((1, 1080), 20.0, np.float32), "pose": np.zeros((1, 3), np.float32),
           "velocity": np.zeros((1, 2), np.float32), "goal": np.array([[5.0, 0.0]], np.float32)}
    for how in ({"planners": {"hold": {"speed_fraction": 0.4}}}, {"hold": {"speed_fraction": 0.4}}):
        policy = make_policy("forte-dwa", predictor="copy-last", local_planner="hold", **how)
        assert policy.config.planners["hold"] == {"speed_fraction": 0.4}
        action, _ = policy.predict(obs)
        assert action[0, 0] == pytest.approx(0.4 * 0.5)  # its own knob, the robot's v_max
    with pytest.raises(ConfigError, match="speed_fractio"):
        make_policy("forte-dwa", predictor="copy-last", local_planner="hold", hold={"speed_fractio": 0.4})
    with pytest.raises(ConfigError, match="come from the robot"):
        make_policy("forte-dwa", predictor="copy-last", local_planner="hold", hold={"v_max": 2.0})
    with pytest.raises(ValueError, match="registered already"):
        planning_registry.register_local("hold", HoldParams, HoldSpeedLocal)


def test_the_policy_hands_each_predictor_only_what_it_consumes():
    entries = available_predictors()
    assert set(entries["cv-track"].consumes) == {"tau", "grid"}
    assert entries["ldm"].consumes == ("aggregate", "grid", "with_base", "keep_samples")
    assert entries["scope"].consumes == ("tau",)
    assert consumed_kwargs("scope", tau=6, grid="g", aggregate="max", with_base=True, keep_samples=True) == {"tau": 6}
    # its own grid only, and no residual base (the VDT weights generate the latents themselves)
    assert consumed_kwargs("vdt", tau=6, grid="g", aggregate="max", with_base=True,
                           keep_samples=False) == {"aggregate": "max", "keep_samples": False}
    assert make_policy("forte-dwa", predictor="ldm", sample_base=True)._state(0).predictor.with_base
    with pytest.raises(ConfigError, match="hands these to the predictor"):
        make_policy("forte-dwa", predictor="cv-track", predictor_kwargs={"tau": 20})
    with pytest.raises(ConfigError, match="hands these to the predictor"):
        make_policy("forte-dwa", predictor="ldm", predictor_kwargs={"with_base": True})


# -- one horizon --------------------------------------------------------------------------------

def test_a_horizon_longer_than_the_model_fails_at_construction():
    with pytest.raises(ConfigError, match="forecasts 10 layers but the planners' horizon is tau=20"):
        make_policy("forte-dwa", predictor="ldm", tau=20)
    with pytest.raises(ConfigError, match="forecasts 10 layers"):
        make_policy("forte-dwa", tau=20)  # the default predictor is a shipped 10-step LDM (ldm-occ)


def test_a_held_horizon_drives_and_the_planners_read_tau_layers():
    env = gym.make("ForteScenario1-v0")
    policy = make_policy("forte-dwa", predictor="ldm", tau=20, horizon_extension="hold", n_samples=1)
    policy.attach_env(env)
    assert policy._states[0].history.tau == 10  # the model reads its own 10 scans
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=np.array([True]))
    assert np.all(np.isfinite(action))
    assert policy.last_records[0].forecast.shape[0] == 20
    env.close()


def test_a_shorter_planning_horizon_reads_the_first_layers_of_a_longer_forecast():
    env = gym.make("ForteScenario1-v0")
    policy = make_policy("forte-dwa", predictor="ldm", tau=5, n_samples=1)
    policy.attach_env(env)
    assert policy._states[0].history.tau == 10
    obs, _ = env.reset(seed=0)
    policy.predict(obs, episode_start=np.array([True]))
    assert policy.last_records[0].forecast.shape[0] == 5
    env.close()


def test_fit_horizon_cuts_or_holds_the_last_layer():
    probs = np.arange(3, dtype=np.float32)[:, None, None] * np.ones((3, 2, 2), np.float32)
    frames = np.arange(9, dtype=np.float64).reshape(3, 3)
    fc = Forecast(probs, frames, n_samples=1)
    held = fit_horizon(fc, 5)
    assert held.probs[:, 0, 0].tolist() == [0, 1, 2, 2, 2] and held.frames[4].tolist() == [6, 7, 8]
    assert fit_horizon(fc, 2).probs[:, 0, 0].tolist() == [0, 1]
    assert fit_horizon(fc, 3) is fc


# -- forecast-closed-loop with every predictor --------------------------------------------------

def test_forecast_closed_loop_runs_every_registered_predictor(capsys):
    from forte_gym.cli import main

    names = sorted(available_predictors())
    assert main(["forecast-closed-loop", "--predictors", ",".join(names), "--envs", "ForteScenario1-v0",
                 "--seeds", "1", "--steps", "11", "--every", "10", "--n-samples", "1", "--thresholds", "0.5",
                 "--torch-threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "1 forecasts" in out
    for n in names:
        assert any(line.split()[:1] == [n] for line in out.splitlines()), n


def test_renamed_knobs_say_their_new_names():
    with pytest.raises(ConfigError, match="v_min is now v_cmd_min"):
        make_policy("forte-dwa", predictor="copy-last", dwa={"v_min": -0.2})
    with pytest.raises(ConfigError, match="v_min is now v_bar_min"):
        make_policy("forte-dwa", predictor="copy-last", tsr={"v_min": 0.3})
    assert make_policy("forte-dwa", predictor="copy-last", dwa={"v_cmd_min": -0.2}).config.planners["dwa"][
        "v_cmd_min"] == -0.2
    with pytest.raises(ConfigError, match="below the robot's v_min"):
        make_policy("forte-dwa", predictor="copy-last", dwa={"v_cmd_min": -0.5})


def test_a_run_folder_from_before_the_planner_namespaces_resumes():
    """A config.json written with one field per planner (and the aggregate in predictor_kwargs)
    agrees with today's config of the same policy; a changed knob still differs."""
    from forte_gym.commands.nav.protocol import config_differences, used_planner_config

    new_cfg = dataclasses.asdict(make_policy("forte-dwa", predictor="ldm", sample_aggregate="mean").config)
    old_cfg = {k: v for k, v in new_cfg.items() if k not in ("planners", "horizon_extension")}
    old_cfg.update(tsr=dict(new_cfg["planners"]["tsr"]), dwa=dict(new_cfg["planners"]["dwa"]), teb={}, astar={},
                   sample_aggregate="max", predictor_kwargs={"aggregate": "mean"})
    later = {"horizon_extension"}  # added at its off value (protocol.ADDED_FIELDS)
    assert used_planner_config(old_cfg) == {k: v for k, v in used_planner_config(new_cfg).items() if k not in later}
    base = {"env_kwargs": {}, "max_steps": None, "personal_space_radius": 0.5, "seeds": {}}
    old = {**base, "resolved": {"m": {"config": old_cfg}}}
    new = {**base, "resolved": {"m": {"config": new_cfg}}}
    assert config_differences(old, new) == []
    old_cfg["dwa"]["n_steps"] = 10
    assert config_differences(old, new) == ["resolved.m.config.planners.dwa.n_steps: 10 in the run folder, 20 now"]
