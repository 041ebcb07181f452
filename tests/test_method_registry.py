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
    assert entries["ldm"].consumes == ("aggregate", "grid", "keep_samples")
    assert entries["scope"].consumes == ("tau",)
    assert consumed_kwargs("scope", tau=6, grid="g", aggregate="max", keep_samples=True) == {"tau": 6}
    # its own grid only (a fixed position embedding)
    assert consumed_kwargs("vdt", tau=6, grid="g", aggregate="max", keep_samples=False) == {
        "aggregate": "max", "keep_samples": False}
    with pytest.raises(ConfigError, match="hands these to the predictor"):
        make_policy("forte-dwa", predictor="cv-track", predictor_kwargs={"tau": 20})
    with pytest.raises(ConfigError, match="hands these to the predictor"):
        make_policy("forte-dwa", predictor="ldm", predictor_kwargs={"keep_samples": True})


def test_the_planners_declarations_decide_whether_the_predictor_keeps_its_samples():
    """FORTE's DWA (chance_alpha) declares it reads the samples: the LDM keeps them; the TEB-like
    band, MPPI, the lattice and DWA without chance_alpha declare nothing: it does not."""
    from forte_gym.planning.forecast import FORECAST_SAMPLES

    st = make_policy("forte-dwa", predictor="ldm")._state(0)
    assert st.local.reads == {FORECAST_SAMPLES} == st.reads and st.predictor.keep_samples
    for variant, kw in (("forte-teb", {}), ("forte-mppi", {}), ("forte-lattice", {}),
                        ("forte-dwa", {"dwa": {"chance_alpha": None}})):
        st = make_policy(variant, predictor="ldm", **kw)._state(0)
        assert st.reads == frozenset() and not st.predictor.keep_samples, variant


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


# -- predict-bench --closed-loop with every predictor --------------------------------------------

def test_predict_bench_closed_loop_runs_every_registered_predictor(capsys):
    from forte_gym.cli import main

    names = sorted(available_predictors())
    assert main(["predict-bench", "--closed-loop", "--methods", ",".join(names), "--envs", "ForteScenario1-v0",
                 "--episodes", "1", "--steps", "11", "--every", "10", "--n-samples", "1", "--motion-thresholds", "0.5",
                 "--threads", "1"]) == 0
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


def test_renamed_forecast_knobs_and_removed_switches_say_so():
    """The local planners' forecast knobs are one nested ``forecast`` namespace: an old key names
    its new place; a removed experiment's switch says it was removed; a nested key is checked."""
    for planner, knob, new in (("dwa", "forecast_margin", "forecast.margin"),
                               ("dwa", "forecast_hold", "forecast.beyond_horizon"),
                               ("dwa", "forecast_extrapolate", "forecast.beyond_horizon"),
                               ("dwa", "extrapolate_lag", "forecast.extrapolate_lag"),
                               ("mppi", "beyond_horizon", "forecast.beyond_horizon"),
                               ("lattice", "forecast_threshold", "forecast.occupied_threshold"),
                               ("teb", "forecast_threshold", "forecast.occupied_threshold")):
        with pytest.raises(ConfigError, match=f"{knob} is now {new}"):
            make_policy("forte-dwa", predictor="copy-last", **{planner: {knob: 1}})
    for planner, knob in (("dwa", "chance_steps"), ("dwa", "n_ramp_v"), ("dwa", "fallback"),
                          ("teb", "risk_speed_cut")):
        with pytest.raises(ConfigError, match=rf"\['{knob}'\] removed in 0.2.0"):
            make_policy("forte-dwa", predictor="copy-last", **{planner: {knob: 1}})
    for field in ("sample_base", "teb_fallback", "teb_risk_speed"):
        with pytest.raises(ConfigError, match=rf"\['{field}'\] removed in 0.2.0"):
            make_policy("forte-teb", predictor="copy-last", **{field: True})
    with pytest.raises(ConfigError, match="unknown key"):
        make_policy("forte-dwa", predictor="copy-last", dwa={"forecast": {"margn": 0.2}})
    with pytest.raises(ValueError, match="beyond_horizon"):
        make_policy("forte-mppi", predictor="copy-last", mppi={"forecast": {"beyond_horizon": "ignore"}})


def test_each_planner_keeps_its_own_forecast_reading_and_a_namespace_merges_into_it():
    """Known answer: the defaults of before the merge, planner by planner (DWA: steps past the
    forecast unchecked, no margin; TEB-like: held, 0.12 m; MPPI and the lattice: extrapolated,
    0.1 m; all: threshold 0.5, lag 5, 0.9 m), FORTE's DWA on top, and a given key merged into
    the variant's namespace."""
    from forte_gym.planning.dwa import DWAParams
    from forte_gym.planning.forecast import ForecastReading
    from forte_gym.planning.lattice import LatticeParams
    from forte_gym.planning.mppi import MPPIParams
    from forte_gym.planning.teb import TEBParams

    common = dict(extrapolate_lag=5, extrapolate_max_shift=0.9, occupied_threshold=0.5)
    assert DWAParams().forecast == ForecastReading("ignore", margin=0.0, **common)
    assert TEBParams().forecast == ForecastReading("hold", margin=0.12, **common)
    assert MPPIParams().forecast == LatticeParams().forecast == ForecastReading("extrapolate", margin=0.1, **common)
    assert not hasattr(MPPIParams(), "tau") and not hasattr(LatticeParams(), "tau")  # read from the forecast
    dwa = make_policy("forte-dwa", predictor="copy-last")._state(0).local.planner.params
    assert dwa.forecast == ForecastReading("extrapolate", margin=0.1, **common) and dwa.n_steps == 20
    pol = make_policy("forte-dwa", predictor="copy-last", dwa={"forecast": {"margin": 0.2}})
    assert pol.config.planners["dwa"]["forecast"] == {"beyond_horizon": "extrapolate", "margin": 0.2}
    assert pol._state(0).local.planner.params.forecast.margin == 0.2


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
