"""One FORTE episode rerun and traced: the forecast the planners read beside the true future.

:func:`trace_episode` runs a FORTE policy on an env with the privileged oracle beside it on the
same history and grid, keeps per cycle the planners' forecast (the policy's own, aged as they
read it, in the current robot frame) and the truth, and names the episode's failure with the
rules of :mod:`forte_gym.metrics.failures` (collision class, phantom blocking, conflict
coverage). It needs a policy, so it lives here, above the metrics.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from forte_gym.metrics.failures import (
    EpisodeTrace,
    classify_collision,
    conflicts_of_drive,
    footprint_max,
)

__all__ = ["trace_episode"]


def corridor_cells(grid: Any, reach: float, half_width: float) -> np.ndarray:
    """(H, W) bool: the cells ahead of the robot (x in (0, reach], |y| <= half_width) in ``grid``."""
    c = grid.cell_centers()
    return (c[..., 0] > 0) & (c[..., 0] <= reach) & (np.abs(c[..., 1]) <= half_width)


class _Recorder:
    """The rollout callbacks of one traced episode: ``before`` (the env at time t) asks the
    oracle and the compared predictors for the future, ``after`` (once the policy acted) keeps
    the forecast the planners read and counts the standing and phantom-blocked cycles."""

    def __init__(self, policy: Any, env: Any, seed: int, threshold: float, reach: float,
                 compare: Mapping[str, Any]) -> None:
        import torch

        from forte_gym.mapping.history import HistoryBuffer
        from forte_gym.prediction.base import make_predictor
        from policies.forte import FORECAST_GRIDS

        self.policy, self.cfg, self.threshold = policy, policy.config, threshold
        self.grid = FORECAST_GRIDS[self.cfg.forecast_grid]
        self.oracle = make_predictor("oracle", tau=self.cfg.tau, grid=self.grid)
        policy.attach_env(env)
        self.oracle.attach_env(env)
        self.compare = dict(compare)
        for pred in self.compare.values():
            if hasattr(pred, "attach_env"):
                pred.attach_env(env)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.drive: list[tuple[np.ndarray, dict[str, np.ndarray]] | None] = []  # with compare: every forecast
        self.dt = float(policy.dt)
        self.robot_r = float(policy.robot.radius)
        self.ahead = corridor_cells(self.grid, reach, self.robot_r + 0.1)
        self.recent: deque = deque(maxlen=self.cfg.tau)  # (pose at t, the planners' forecast in F_t)
        self.standing = self.phantom = 0
        self.hist = HistoryBuffer(max(self.cfg.tau, 10), self.dt, policy.sensor)
        self.now: dict[str, Any] = {}

    def before(self, obs: Any, env: Any) -> None:
        """The env at time t: the oracle's true future (and each compared forecast) from here."""
        from forte_gym.mapping.transform import transform_grids
        from policies.forte import fit_horizon

        cfg, grid = self.cfg, self.grid
        self.hist.push(obs["scan"], obs["pose"], obs["velocity"])
        self.now["pose"] = pose = np.asarray(obs["pose"], dtype=np.float64)
        tf = fit_horizon(self.oracle.forecast(self.hist.as_history(), n_samples=1), cfg.tau)
        self.now["truth"] = transform_grids(tf.probs, tf.frames, pose, grid) >= 0.5
        self.now["side"] = {}
        for name, pred in self.compare.items():
            f = fit_horizon(pred.forecast(self.hist.as_history(), n_samples=cfg.n_samples, generator=self.generator),
                            cfg.tau)
            self.now["side"][name] = transform_grids(f.probs, f.frames, pose, grid).astype(np.float16)

    def after(self, obs: Any, action: Any, reward: Any, info: Any) -> None:
        """The forecast the planners read at time t, and whether the robot stood before a phantom."""
        from scipy import ndimage

        from forte_gym.mapping.transform import transform_grids
        from policies.forte import aged_forecast

        st = self.policy._state(0)
        if st.forecast is None:
            if self.compare:
                self.drive.append(None)
            return
        probs, frames = aged_forecast(st.forecast, st.forecast_age - 1)
        fc = transform_grids(probs, frames, self.now["pose"], self.grid)
        self.recent.append((self.now["pose"], fc))
        if self.compare:
            self.drive.append((self.now["pose"], {self.policy.predictor_name: fc.astype(np.float16), **self.now["side"]}))
        truth = self.now["truth"]
        free = ~ndimage.binary_dilation(truth, structure=np.ones((1, 3, 3), bool))
        phantom = bool(((fc[:5] >= self.threshold) & free[:5] & self.ahead[None]).any())
        truly = bool((truth[:5] & self.ahead[None]).any())
        standing = abs(float(obs["velocity"][0])) < 0.05
        self.standing += standing
        self.phantom += standing and phantom and not truly

    def collision_coverage(self, ro: Any) -> dict[int, bool | None]:
        """``covered[L]``: did the forecast made L steps before the collision show the colliding
        walker (the one nearest the robot at the end) at its spot (None: off that grid)?"""
        from forte_gym.geometry import inverse_transform_points

        hum = ro.humans[-1]  # the walkers at the collision (after step T)
        d = np.linalg.norm(hum[:, :2] - ro.xy[-1], axis=1) - hum[:, 4]
        j = int(np.argmin(d))
        spot, r_j = hum[j, :2], float(hum[j, 4])
        covered: dict[int, bool | None] = {}
        for lead, (pose_t, fc_t) in enumerate(reversed(self.recent), start=1):
            if lead > len(fc_t):
                break
            p_local = inverse_transform_points(pose_t, spot[None])[0]
            m = footprint_max(fc_t[lead - 1], self.grid, p_local, r_j + 0.5 * self.grid.resolution)
            covered[lead] = None if m is None else m >= self.threshold
        return covered


def trace_episode(policy: Any, env: Any, seed: int, threshold: float = 0.5, lead_min: int = 3,
                  reach: float = 1.0, phantom_timeout_s: float = 3.0, compare: Mapping[str, Any] | None = None,
                  conflict_margin: float = 0.3) -> EpisodeTrace:
    """Run ``policy`` (a ``FortePolicy``) on ``env`` from ``env.reset(seed=seed)`` and trace it
    (module docstring; the rules and their parameters: :mod:`forte_gym.metrics.failures`). The
    oracle runs beside it on the same history and grid. ``compare`` (name -> predictor on the
    policy's forecast grid, attached to nothing yet) adds the conflict coverage of the planners'
    forecast (named after the policy's predictor) and of each of them."""
    from forte_gym.rollout import rollout

    rec = _Recorder(policy, env, seed, threshold, reach, compare or {})
    rec.hist.reset()
    ro = rollout(env, policy, seed, before_step=rec.before, on_step=rec.after)
    failure, covered = None, {}
    if ro.outcome == "collision_pedestrian" and len(ro.humans):
        covered = rec.collision_coverage(ro)
        failure = classify_collision(covered, lead_min)
    elif ro.outcome == "timeout":
        failure = "phantom" if rec.phantom * rec.dt >= phantom_timeout_s else "timeout"
    elif ro.outcome != "success":
        failure = ro.outcome
    conflicts = (conflicts_of_drive(rec.drive, np.asarray(ro.xy), ro.humans, rec.robot_r, rec.grid, conflict_margin)
                 if rec.compare else [])
    return EpisodeTrace(str(getattr(env.spec, "id", "")), int(seed), ro.outcome, failure, covered,
                        rec.phantom * rec.dt, rec.standing * rec.dt, ro.steps, conflicts)
