"""Simple predictors behind the Predictor interface: copy-last and the privileged oracle."""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from forte_gym.geometry import se2_compose, se2_relative
from forte_gym.mapping.alignment import align_scans, forte_prediction_frame
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.ogm import scans_to_ogm
from forte_gym.prediction.base import Forecast, History


class CopyLastPredictor:
    """The world is frozen: every future step is the last scan's OGM, expressed in F^_{t+1}.

    Deterministic; ``n_samples`` and ``generator`` are accepted and ignored.
    """

    name = "copy-last"

    def __init__(self, tau: int = 10, grid: GridSpec = DEFAULT_GRID, **_: Any) -> None:
        self.tau, self.grid = int(tau), grid

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        frame = forte_prediction_frame(history.poses, history.velocities, history.dt)
        last = align_scans(np.asarray(history.scans)[-1:], np.asarray(history.poses)[-1:], frame, self.grid)[0]
        probs = np.broadcast_to(last, (self.tau, *last.shape)).copy()
        return Forecast(probs=probs, frames=np.tile(frame, (self.tau, 1)), n_samples=1)


class OraclePredictor:
    """Privileged oracle: the true future OGMs in the FORTE frame F^_{t+1} (an upper bound).

    Needs the environment (``OraclePredictor(env=env)`` or ``attach_env(env)``) and calls
    ``env.unwrapped.privileged_future_scans(poses (k, 3)) -> (k, n_beams)``: scan j cast from
    ``poses[j]`` with the crowd advanced j + 1 steps. All k scans are cast from the world
    pose of F^_{t+1}, so step k is what the sensor would see from the prediction frame at
    time t + k. F^_{t+1} is estimated in the history's odometry frame; it is carried over to
    the simulator's true pose through the relative motion from the last history pose, so
    odometry drift does not misplace it. On a dataset the oracle is the ground truth itself
    (the prediction benchmark handles that case without an env).
    """

    name = "oracle"

    def __init__(self, env: Any = None, tau: int = 10, grid: GridSpec = DEFAULT_GRID, **_: Any) -> None:
        self.tau, self.grid, self.env = int(tau), grid, env

    def attach_env(self, env: Any) -> OraclePredictor:
        self.env = env
        return self

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        if self.env is None:
            raise RuntimeError("OraclePredictor needs the env: OraclePredictor(env=env) or attach_env(env)")
        u = self.env.unwrapped
        frame = forte_prediction_frame(history.poses, history.velocities, history.dt)
        delta = se2_relative(np.asarray(history.poses[-1], dtype=np.float64), frame)
        world_frame = se2_compose(np.asarray(u.robot_pose, dtype=np.float64), delta)
        scans = np.asarray(u.privileged_future_scans(np.tile(world_frame, (self.tau, 1))))
        angles = getattr(u, "lidar_angles", None)
        probs = scans_to_ogm(scans, self.grid, angles)
        return Forecast(probs=probs, frames=np.tile(frame, (self.tau, 1)), n_samples=1)
