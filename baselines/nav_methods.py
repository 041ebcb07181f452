"""The baselines' registry entries: their navigation methods, their predictors and the hooks of
their commands.

``setup.py`` declares the tables as entry points, so ``policies.make_policy``,
``forte_gym.prediction.base.make_predictor`` and the CLI find them without the core naming this
package:

- ``forte_gym.methods``: ``NAV_METHODS`` (``make_policy("height")``, ``make_policy("scope")``, ...);
- ``forte_gym.predictors``: ``PREDICTORS`` (``make_predictor("scope")``, ...);
- ``forte_gym.commands``: ``COMMAND_HOOKS`` (what ``forte-gym train-scope``, ``import-scope`` and
  ``train-height`` call; ``forte_gym.commands.hooks``).

Kept light: everything heavy is imported inside the factories (see ``policies.registry``).
"""
from __future__ import annotations

from functools import partial
from typing import Any


def _scope(predictor: str, n_samples: int, horizon: int, **options: Any):
    from baselines.scope_pipeline import make_scope_pipeline

    return make_scope_pipeline(predictor, n_samples=n_samples, horizon=horizon, **options)


def _scope_realtime(predictor: str, **options: Any):
    from baselines.scope_pipeline import REALTIME_SCOPE, make_scope_pipeline, realtime_dtype

    kw = {**REALTIME_SCOPE, **options}
    return make_scope_pipeline(predictor, **{**kw, "dtype": realtime_dtype(kw["dtype"])})


def _pipeline_oracle(forecast_every: int, **options: Any):
    from baselines.scope_pipeline import make_scope_pipeline

    return make_scope_pipeline("oracle", n_samples=1, horizon=6, forecast_every=forecast_every,
                               name=f"scope-pipeline-oracle{'-rt' if forecast_every > 1 else ''}", **options)


def _height(**options: Any):
    from baselines.height import make_height

    return make_height(**options)


NAV_METHODS: dict[str, dict[str, Any]] = {
    "height": {"make": _height, "local_planner": "--",
               "description": "HEIGHT-style PPO agent (SB3, shipped baselines/height/assets/height_ppo.zip)"},
    "scope": {"make": partial(_scope, "scope", 8, 10), "local_planner": "DWA",
              "description": "SCOPE (N_s = 8, 10 steps) -> A* -> DWA"},
    "scope++": {"make": partial(_scope, "scope++", 8, 10), "local_planner": "DWA",
                "description": "SCOPE++ (N_s = 8, 10 steps) -> A* -> DWA"},
    "so-scope": {"make": partial(_scope, "so-scope", 1, 10), "local_planner": "DWA",
                 "description": "SO-SCOPE (deterministic, 10 steps) -> A* -> DWA"},
    "so-scope-6": {"make": partial(_scope, "so-scope", 1, 6), "local_planner": "DWA",
                   "description": "SO-SCOPE as SCOPE's own stack runs it (1 sample, 6 steps) -> A* -> DWA"},
    # the stochastic models in the setting SCOPE's own stack runs SO-SCOPE in: what 2 CPU cores
    # can evaluate (N_s = 8, 10 steps is about 8 s per forecast on one thread)
    "scope-6": {"make": partial(_scope, "scope", 1, 6), "local_planner": "DWA",
                "description": "SCOPE, 1 sample, 6 steps (SCOPE's stack setting) -> A* -> DWA"},
    "scope++-6": {"make": partial(_scope, "scope++", 1, 6), "local_planner": "DWA",
                  "description": "SCOPE++, 1 sample, 6 steps (SCOPE's stack setting) -> A* -> DWA"},
    # the same at the rate this CPU sustains (baselines.scope_pipeline.REALTIME_SCOPE): the rows
    # the 2-core machine can afford at 20 seeds per scenario
    **{f"{m}-rt": {"make": partial(_scope_realtime, m), "local_planner": "DWA",
                   "description": f"{label}, 1 sample, 6 steps, a forecast every 0.6 s (1.7 Hz, the rate one Xeon "
                                  f"core sustains in bf16; bf16 where the CPU has it, else float32) -> A* -> DWA"}
       for m, label in (("scope", "SCOPE"), ("scope++", "SCOPE++"), ("so-scope", "SO-SCOPE"))},
    # diagnostics of those rows: the same A* + DWA pipeline fed the privileged true future over
    # 6 steps, every cycle and at the -rt rows' rate, so the pipeline's ceiling and the cost of
    # the rate are measured apart from the predictor
    "scope-pipeline-oracle": {"make": partial(_pipeline_oracle, 1), "local_planner": "DWA", "privileged": True,
                              "description": "the SCOPE pipeline (A* -> DWA) on the oracle forecast, 6 steps, 10 Hz"},
    "scope-pipeline-oracle-rt": {"make": partial(_pipeline_oracle, 6), "local_planner": "DWA", "privileged": True,
                                 "description": "the same with a forecast every 0.6 s (the -rt rows' rate)"},
}

# the SCOPE family as predictors (forte_gym.prediction.base.PredictorEntry fields): each takes
# the planners' horizon (tau <= 10) and reads its own 10 past scans (ScopePredictor.history_length)
PREDICTORS: dict[str, dict[str, Any]] = {
    "scope": {"factory": "baselines.scope.predictor:make_scope_predictor", "consumes": ("tau",),
              "description": "SCOPE (ConvLSTM VAE, Monte-Carlo samples)"},
    "scope++": {"factory": "baselines.scope.predictor:make_scope_plus_plus_predictor", "consumes": ("tau",),
                "description": "SCOPE++ (SCOPE with the static map input)"},
    "so-scope": {"factory": "baselines.scope.predictor:make_so_scope_predictor", "consumes": ("tau",),
                 "description": "SO-SCOPE (deterministic, statistical uncertainty)"},
}

# what forte-gym's train-scope, import-scope and train-height call (forte_gym.commands.hooks):
# hook name -> "module:attr", imported on first use
COMMAND_HOOKS: dict[str, str] = {
    "scope.methods": "baselines.scope.model:METHODS",
    "scope.recipes": "baselines.scope.train:SCOPE_RECIPES",
    "scope.train_config": "baselines.scope.train:ScopeTrainConfig",
    "scope.train": "baselines.scope.train:train_scope",
    "scope.import_reference": "baselines.scope.reference:import_reference_checkpoint",
    "scope.load_network": "baselines.scope.checkpoint:load_network",
    "height.train_config": "baselines.height.train:TrainConfig",
    "height.train": "baselines.height.train:train",
}
