"""Simple predictors behind the Predictor interface: copy-last, constant-velocity occupancy
flow (cv-flow) and the privileged oracle."""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from forte_gym.geometry import se2_compose, se2_relative
from forte_gym.mapping.alignment import align_scans, forte_prediction_frame
from forte_gym.mapping.extrapolate import extrapolate_layers
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.ogm import scans_to_ogm
from forte_gym.mapping.static_map import DEFAULT_STATIC_MAP, StaticMapParams, static_params
from forte_gym.prediction.base import Forecast, History
from forte_gym.spec import CONTROL_DT


class CopyLastPredictor:
    """The world is frozen: every future step is the last scan's OGM, expressed in F^_{t+1}.

    Deterministic; ``n_samples`` and ``generator`` are accepted and ignored.
    """

    name = "copy-last"

    def __init__(self, tau: int = 10, grid: GridSpec = DEFAULT_GRID) -> None:
        self.tau, self.grid = int(tau), grid

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        frame = forte_prediction_frame(history.poses, history.velocities, history.dt)
        last = align_scans(np.asarray(history.scans)[-1:], np.asarray(history.poses)[-1:], frame, self.grid,
                           history.sensor.angles, history.sensor.max_range)[0]
        probs = np.broadcast_to(last, (self.tau, *last.shape)).copy()
        return Forecast(probs=probs, frames=np.tile(frame, (self.tau, 1)), n_samples=1)


def flow_forecast(past_ogm: np.ndarray, static: np.ndarray, tau: int, lag: int, max_shift_cells: float) -> np.ndarray:
    """Constant-velocity occupancy flow on aligned OGMs: (T, H, W) past (oldest first, the
    last at time t) and an (H, W) static mask -> (tau, H, W) float32 future layers t+1..t+tau.

    Occupied cells of the last OGM outside ``static`` are dynamic; each is matched to the
    nearest dynamic cell ``lag`` steps earlier and its displacement, when at most
    ``max_shift_cells``, is continued: layer k holds it shifted by k / lag times that
    displacement (:func:`forte_gym.mapping.extrapolate.extrapolate_layers`). Static cells persist.
    Nearest-cell matching reads motion across a LiDAR arc (a pedestrian walking toward or away
    from the robot) well and underestimates motion along the arc (a crosser seen side-on).
    """
    past = np.asarray(past_ogm) >= 0.5
    st = np.asarray(static) >= 0.5
    lag = int(min(lag, len(past) - 1))
    out = np.broadcast_to(past[-1] & st, (tau, *st.shape)).copy()
    if lag >= 1:
        out |= extrapolate_layers(past[-1 - lag] & ~st, past[-1] & ~st, lag, tau, max_shift_cells)
    else:
        out |= past[-1][None]
    return out.astype(np.float32)


class ForteInputsPredictor:
    """A deterministic predictor computed from the FORTE inputs (aligned past OGMs and the
    static map's binary mask, ``prepare_forte_inputs``): subclasses set ``tau`` and ``grid``
    and implement ``forecast_from_inputs(past_ogm, static_binary, dt) -> (tau, H, W)``.
    ``static_map``: the static map's parameters (``static_threshold=`` of the subclasses sets its
    binary threshold, :func:`forte_gym.mapping.static_map.static_params`)."""

    tau: int
    grid: GridSpec
    static_map: StaticMapParams = DEFAULT_STATIC_MAP

    def forecast_from_inputs(self, past_ogm: np.ndarray, static_binary: np.ndarray, dt: float = CONTROL_DT) -> np.ndarray:
        raise NotImplementedError

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        from forte_gym.mapping.pipeline import prepare_forte_inputs

        inp = prepare_forte_inputs(history, self.grid, self.static_map)
        probs = self.forecast_from_inputs(inp.past_ogm, inp.static_binary, history.dt)
        return Forecast(probs=probs, frames=np.tile(np.asarray(inp.frame, dtype=np.float64), (self.tau, 1)),
                        n_samples=1)


class ConstantVelocityFlowPredictor(ForteInputsPredictor):
    """Occupancy moves on at the velocity it had: a no-learning baseline that predicts motion.

    From the FORTE inputs (past scans aligned to F^_{t+1}, Bayesian static map; see
    ``forte_gym.mapping.pipeline.prepare_forte_inputs``), every non-static occupied cell keeps
    the cell-wise velocity read over the last ``lag`` steps (:func:`flow_forecast`); no
    objects are detected or tracked. ``max_speed`` (m/s) caps a plausible displacement, so a
    cell newly seen far from any earlier one stays put. Deterministic; ``n_samples`` ignored.
    """

    name = "cv-flow"

    def __init__(self, tau: int = 10, grid: GridSpec = DEFAULT_GRID, lag: int = 3, max_speed: float = 1.6,
                 static_threshold: float | None = None) -> None:
        self.tau, self.grid, self.lag, self.max_speed = int(tau), grid, int(lag), float(max_speed)
        self.static_map = static_params(static_threshold)

    def forecast_from_inputs(self, past_ogm: np.ndarray, static_binary: np.ndarray, dt: float = CONTROL_DT) -> np.ndarray:
        """Aligned (T, H, W) past OGMs + (H, W) static mask -> (tau, H, W) float32 forecast."""
        max_cells = self.max_speed * self.lag * dt / self.grid.resolution
        return flow_forecast(past_ogm, static_binary, self.tau, self.lag, max_cells)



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

    A crowd that reacts to the robot (env ``robot_interaction="visible"``, or ``"partial"``
    with someone drawn) has no single true future: it depends on what the robot will do.
    There the oracle shows the crowd rolled forward with a copy of the robot that keeps
    following its last command (the robot's velocity smoother and unicycle kinematics, no
    collisions), recomputed at every ``forecast`` call, i.e. every planning cycle. It is exact
    while the robot repeats that command and an approximation otherwise; along plain-DWA
    drives in the pedsim/visible crowd its mean pedestrian position error 10 steps ahead is
    about 4 mm near the robot (``docs/crowd.md``, ``docs/crowd/oracle_error.py``). With an
    invisible crowd it is exact.
    """

    name = "oracle"

    def __init__(self, env: Any = None, tau: int = 10, grid: GridSpec = DEFAULT_GRID) -> None:
        self.tau, self.grid, self.env = int(tau), grid, env

    def attach_env(self, env: Any) -> OraclePredictor:
        self.env = env
        return self

    def prediction_frames(self, history: History) -> tuple[np.ndarray, np.ndarray]:
        """F^_{t+1} in the history's odometry frame and its world pose in the simulator (the
        odometry's relative motion from the last history pose carried onto the true pose)."""
        if self.env is None:
            raise RuntimeError(f"{type(self).__name__} needs the env: {type(self).__name__}(env=env) or attach_env(env)")
        frame = forte_prediction_frame(history.poses, history.velocities, history.dt)
        delta = se2_relative(np.asarray(history.poses[-1], dtype=np.float64), frame)
        return frame, se2_compose(np.asarray(self.env.unwrapped.robot_pose, dtype=np.float64), delta)

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        frame, world_frame = self.prediction_frames(history)
        scans = np.asarray(self.env.unwrapped.privileged_future_scans(np.tile(world_frame, (self.tau, 1))))
        probs = scans_to_ogm(scans, self.grid, history.sensor.angles, history.sensor.max_range)
        return Forecast(probs=probs, frames=np.tile(frame, (self.tau, 1)), n_samples=1)
