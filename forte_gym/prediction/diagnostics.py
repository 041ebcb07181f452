"""Privileged constant-velocity forecasts: what perfect tracking would give a planner.

Each reads the simulator's true pedestrian states at the current step, moves every selected
pedestrian on at its true current velocity (a straight line, no interaction), and casts the
env's own LiDAR from the oracle's world frame of F^_{t+1} at t+1 .. t+tau, walls and pillars
included, exactly as the oracle (:class:`~forte_gym.prediction.simple.OraclePredictor`) casts
the true future. Read against the oracle and against a sensor-only forecast, they split what a
forecast misses into three parts:

- ``cv-true``: every pedestrian. Oracle minus this row: the motion model (routes, turns,
  departures, avoidance), what only a learned forecast can take.
- ``cv-true-memory``: the pedestrians a beam hit within the last ``memory_s`` seconds (3 s
  by default). This row minus the next: what a tracker that remembers could take back.
- ``cv-true-scan``: the pedestrians a beam of the current scan hits. This row minus a
  sensor-only tracker (cv-track): the tracking from the scans.

No rollout of the crowd is needed (the states are the current ones), so in a crowd that
reacts to the robot they are as exact as in the invisible one. Privileged: never a method.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.ogm import scans_to_ogm
from forte_gym.prediction.base import Forecast
from forte_gym.prediction.simple import OraclePredictor

__all__ = ["SELECTIONS", "TrueConstantVelocityPredictor", "make_cv_true", "make_cv_true_memory", "make_cv_true_scan"]

# which pedestrians each diagnostic moves on: every one, those seen within its memory, those
# in the current scan
SELECTIONS = ("all", "memory", "scan")


class TrueConstantVelocityPredictor(OraclePredictor):
    """The selected pedestrians' true current states at constant velocity, cast as scans
    (module docstring). ``selection``: one of :data:`SELECTIONS`; ``memory_s``: for
    ``"memory"``, how long after the last beam hit a pedestrian is still forecast (s)."""

    def __init__(self, env: Any = None, tau: int = 10, grid: GridSpec = DEFAULT_GRID, selection: str = "all",
                 memory_s: float = 3.0) -> None:
        if selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
        if not (np.isfinite(memory_s) and memory_s >= 0):
            raise ValueError(f"memory_s must be a finite number >= 0, got {memory_s!r}")
        super().__init__(env=env, tau=tau, grid=grid)
        self.selection, self.memory_s = selection, float(memory_s)
        self.name = {"all": "cv-true", "memory": "cv-true-memory", "scan": "cv-true-scan"}[selection]

    def selected_humans(self) -> np.ndarray:
        """(M, 5) true current states (x, y, vx, vy, radius) of the pedestrians this row moves on."""
        u = self.env.unwrapped
        memory = {"all": None, "memory": self.memory_s, "scan": None}[self.selection]
        states, seen = u.privileged_seen_humans(memory)
        states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
        return states if self.selection == "all" else states[np.asarray(seen, dtype=bool)]

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        frame, world_frame = self.prediction_frames(history)
        h = self.selected_humans()
        t = history.dt * np.arange(1, self.tau + 1)[:, None, None]  # (tau, 1, 1) s ahead
        xy = h[None, :, :2] + t * h[None, :, 2:4]  # (tau, M, 2)
        disks = np.concatenate([xy, np.broadcast_to(h[None, :, 4:5], (self.tau, len(h), 1))], axis=-1)
        scans = np.asarray(self.env.unwrapped.privileged_scans_of(np.tile(world_frame, (self.tau, 1)), disks))
        probs = scans_to_ogm(scans, self.grid, history.sensor.angles, history.sensor.max_range)
        return Forecast(probs=probs, frames=np.tile(frame, (self.tau, 1)), n_samples=1,
                        info={"pedestrians": len(h)})


def make_cv_true(**kw: Any) -> TrueConstantVelocityPredictor:
    return TrueConstantVelocityPredictor(selection="all", **kw)


def make_cv_true_memory(**kw: Any) -> TrueConstantVelocityPredictor:
    return TrueConstantVelocityPredictor(selection="memory", **kw)


def make_cv_true_scan(**kw: Any) -> TrueConstantVelocityPredictor:
    return TrueConstantVelocityPredictor(selection="scan", **kw)
