"""What a run folder fixes (forte_gym.commands.nav.protocol): removed and renamed configuration
fields of folders written before a release cleanup still compare with today's config."""
from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

from forte_gym.commands.nav.protocol import REMOVED_FIELDS, config_differences, used_planner_config
from policies import get_method, make_policy

ROOT = Path(__file__).resolve().parents[1]
BASE = {"env_kwargs": {}, "max_steps": None, "personal_space_radius": 0.5, "seeds": {}}


def _folder(config: dict) -> dict:
    return {**BASE, "resolved": {"m": {"overrides": {}, "predictor": "cv-track", "config": config}}}


def _today() -> dict:
    return dataclasses.asdict(make_policy("forte-dwa", predictor="cv-track").config)


def _as_written_before(cfg: dict) -> dict:
    """Today's forte-dwa config as a folder written before the cleanup records it: the removed
    fields at their off values, DWA's forecast reading as its two switches and margin."""
    old = copy.deepcopy(cfg)
    old.update(sample_base=False, teb_fallback=False, teb_risk_speed=False)
    dwa = old["planners"]["dwa"]
    reading = dwa.pop("forecast")
    assert reading == {"beyond_horizon": "extrapolate", "margin": 0.1}
    dwa.update(forecast_margin=0.1, forecast_hold=True, forecast_extrapolate=True, chance_steps=None,
               hard_last_sample=False, n_ramp_v=0, ramp_when="blocked", fallback="least_penetration")
    return old


def test_removed_fields_at_their_off_value_agree_and_on_differ():
    """Known answer: a folder holding every removed field at the value that gives today's behaviour
    (REMOVED_FIELDS) and DWA's old forecast knobs agrees with today's config; one with a removed
    field on, or an old knob at another value, differs on exactly that field."""
    today = _today()
    old = _as_written_before(today)
    assert used_planner_config(old) == used_planner_config(today)
    assert config_differences(_folder(old), _folder(today)) == []
    assert REMOVED_FIELDS["teb_fallback"] is False and REMOVED_FIELDS["planners.dwa.chance_steps"] is None
    for path, value, line in (
            (("teb_fallback",), True, "resolved.m.config.teb_fallback: True in the run folder, '<absent>' now"),
            (("planners", "dwa", "chance_steps"), 10,
             "resolved.m.config.planners.dwa.chance_steps: 10 in the run folder, '<absent>' now"),
            (("planners", "dwa", "fallback"), "latest_hit",
             "resolved.m.config.planners.dwa.fallback: 'latest_hit' in the run folder, '<absent>' now"),
            (("planners", "dwa", "forecast_margin"), 0.0,
             "resolved.m.config.planners.dwa.forecast.margin: 0.0 in the run folder, 0.1 now"),
            (("planners", "dwa", "forecast_extrapolate"), False,
             "resolved.m.config.planners.dwa.forecast.beyond_horizon: 'hold' in the run folder, 'extrapolate' now"),
            (("predictor_kwargs", "residual_gain"), [0.5] * 10,
             "resolved.m.config.predictor_kwargs.residual_gain: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5] "
             "in the run folder, '<absent>' now")):
        on = copy.deepcopy(old)
        entry = on
        for k in path[:-1]:
            entry = entry[k]
        entry[path[-1]] = value
        assert config_differences(_folder(on), _folder(today)) == [line]


def test_a_committed_run_folder_resumes_with_todays_config():
    """A folder committed before the cleanup (its config holds sample_base, teb_fallback and
    teb_risk_speed at false and DWA's forecast_hold / forecast_extrapolate / forecast_margin)
    agrees with the config the same method and overrides give today."""
    folder = json.loads((ROOT / "docs/results/chance/var_dense45_cv/config.json").read_text())
    recorded = folder["resolved"]["forte-dwa"]
    assert recorded["config"]["teb_fallback"] is False and recorded["config"]["planners"]["dwa"]["forecast_hold"]
    spec = get_method("forte-dwa")
    options = spec.options(folder["invocations"][-1]["predictor"], recorded["overrides"])
    now = {**folder, "resolved": {"forte-dwa": spec.describe(spec.make(**options), options)}}
    assert config_differences(folder, now) == []
