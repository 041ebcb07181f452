"""Why did a FORTE episode fail? The rules that name it: a missed walker, a late forecast, or a
phantom that blocked; and how often a forecast covered the walkers the robot passed close to.

The rerun that feeds these rules (``forte_gym.commands.trace.episode.trace_episode``, behind
``forte-gym trace-failures``) keeps, cycle by cycle, the forecast the planners read (the
policy's own, aged as they read it, in the current robot frame) beside the true future
occupancy (the privileged oracle on the same history, the same grid). The rules:

* a **pedestrian collision** at step T with walker j is classed by the earliest *lead* L
  (steps before T) at which a forecast showed j's footprint at its collision position in its
  layer L (:func:`classify_collision`): ``"seen"`` when some forecast made at least
  ``lead_min`` steps (0.3 s) ahead covered it (the forecast was right; the planner did not get
  out of the way), ``"late"`` when only forecasts made closer than that did, ``"off-grid"``
  when none did and the spot lay outside the grids of the last forecasts before the contact
  (beside or behind the robot on the forward grid), and ``"missed"`` when none did although
  the spot was on their grid (a false negative);
* along every episode, **phantom blocking**: the seconds the robot stood (|v| < 0.05 m/s)
  while the forecast marked cells in its way (the corridor ``reach`` m ahead, its width plus
  a margin, layers 1-5) that the truth left free (not within one cell of a true occupied
  cell) and the truth had nothing in that corridor; a timeout with at least
  ``phantom_timeout_s`` of it is classed ``"phantom"``;
* with ``compare`` predictors, **conflict coverage** (:func:`conflicts_of_drive`,
  :func:`coverage_summary`): for every instant t + k (k = 1 .. tau) at which a walker comes
  within ``conflict_margin`` (0.3 m) of the robot's footprint at the position the robot
  actually had then, the probability that each forecast made at t gave that walker's true
  footprint in its layer k (the max over the footprint; the planners' forecast and each
  compared predictor's, all on the same history and grid). A collision's class reads one spot;
  this reads every close pass of a drive, so it says which forecast showed the walkers the
  robot actually had to get out of the way of, and how far ahead.

The classes count false negatives (``missed``), false positives of the forecast (``phantom``)
and late forecasts (``late``). Everything here is a pure function of recorded forecasts,
tested on hand-made coverage.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["EpisodeTrace", "Conflict", "classify_collision", "conflicts_of_drive", "coverage_summary", "footprint_max",
           "COLLISION_CLASSES"]

COLLISION_CLASSES = ("seen", "late", "missed", "off-grid")


def classify_collision(covered: Mapping[int, bool | None], lead_min: int = 3) -> str:
    """The class of a collision from ``covered[L]``: whether the forecast made L steps before
    it showed the walker at the collision spot (None: the spot was off that forecast's grid).
    ``"seen"``: shown at some lead >= ``lead_min``; ``"late"``: shown only closer; else
    ``"off-grid"`` when the spot was off the grid at every lead < ``lead_min`` (the contact was
    beside or behind the robot, where a forward grid does not look), else ``"missed"``."""
    shown = [lead for lead, c in covered.items() if c]
    if any(lead >= lead_min for lead in shown):
        return "seen"
    if shown:
        return "late"
    final = [covered[lead] for lead in covered if lead < lead_min]
    if all(c is None for c in final):
        return "off-grid"
    return "missed"


@dataclass(frozen=True)
class Conflict:
    """One close pass: at step ``t + k`` walker ``walker`` was within the margin of the robot;
    ``p[name]`` is forecast ``name``'s probability (made at step t, layer k) over that walker's
    true footprint; ``steps_to_end`` = steps from t to the end of the episode."""

    t: int
    k: int
    walker: int
    steps_to_end: int
    p: dict[str, float]


def conflicts_of_drive(forecasts: list[tuple[np.ndarray, dict[str, np.ndarray]] | None], robot_xy: np.ndarray,
                       humans: list[np.ndarray], robot_radius: float, grid: Any,
                       margin: float = 0.3) -> list[Conflict]:
    """The close passes of one drive. ``forecasts[t]`` = (pose at step t (3,), {name: (tau, H, W)
    forecast in the robot frame of step t}), or None for a step without a forecast;
    ``robot_xy[t]`` the robot's position at step t (``Rollout.xy``: index 0 before the first
    step); ``humans[t]`` the walkers (x, y, vx, vy, r) after step t + 1 (``Rollout.humans``). Walkers whose footprint is off the grid of the
    forecast are left out (a forward grid cannot show them)."""
    from forte_gym.geometry import inverse_transform_points

    out: list[Conflict] = []
    n = len(forecasts)
    for t, entry in enumerate(forecasts):
        if entry is None:
            continue
        pose, fcs = entry
        tau = min(len(f) for f in fcs.values())
        for k in range(1, tau + 1):
            if t + k > min(n, len(humans)) or t + k >= len(robot_xy):
                break
            hum = np.asarray(humans[t + k - 1])
            if not len(hum):
                continue
            gap = np.linalg.norm(hum[:, :2] - robot_xy[t + k], axis=1) - hum[:, 4] - robot_radius
            for j in np.nonzero(gap < margin)[0]:
                xy = inverse_transform_points(pose, hum[j, :2][None])[0]
                ps = {name: footprint_max(np.asarray(f[k - 1], dtype=np.float32), grid, xy,
                                           float(hum[j, 4]) + 0.5 * grid.resolution) for name, f in fcs.items()}
                if any(v is None for v in ps.values()):
                    continue
                out.append(Conflict(t, k, int(j), n - t, {name: float(v) for name, v in ps.items()}))
    return out


def coverage_summary(conflicts: list[Conflict], threshold: float = 0.5,
                     unions: Mapping[str, tuple[str, ...]] | None = None) -> dict[str, dict[str, float]]:
    """{forecast: {"all", "k<=5", "k>5": fraction of the close passes it covered (p >= threshold),
    "n": close passes}}; ``unions`` adds rows for the per-cell max of several forecasts
    (e.g. {"ldm+cv-track": ("ldm", "cv-track")}: the max over a footprint of a per-cell max is
    the max of the footprint maxima)."""
    if not conflicts:
        return {}
    names = list(conflicts[0].p)
    rows = {name: [c.p[name] for c in conflicts] for name in names}
    for label, parts in (unions or {}).items():
        rows[label] = [max(c.p[x] for x in parts) for c in conflicts]
    near = np.array([c.k <= 5 for c in conflicts])
    out = {}
    for name, ps in rows.items():
        hit = np.asarray(ps) >= threshold
        out[name] = {"all": float(hit.mean()), "k<=5": float(hit[near].mean()) if near.any() else float("nan"),
                     "k>5": float(hit[~near].mean()) if (~near).any() else float("nan"), "n": float(len(ps))}
    return out


@dataclass
class EpisodeTrace:
    """One traced episode: its outcome, the failure class (None for a success), the coverage of
    the colliding walker by lead, and the phantom and standing times (s)."""

    env_id: str
    seed: int
    outcome: str
    failure: str | None
    covered: dict[int, bool | None] = field(default_factory=dict)
    phantom_blocked_s: float = 0.0
    standing_s: float = 0.0
    steps: int = 0
    conflicts: list[Conflict] = field(default_factory=list)  # with ``compare`` predictors only

    def row(self) -> dict[str, Any]:
        leads = ";".join(f"{k}:{'-' if v is None else int(v)}" for k, v in sorted(self.covered.items()))
        return {"env": self.env_id, "seed": self.seed, "outcome": self.outcome, "failure": self.failure or "",
                "phantom_blocked_s": round(self.phantom_blocked_s, 2), "standing_s": round(self.standing_s, 2),
                "steps": self.steps, "covered_by_lead": leads}


def footprint_max(prob: np.ndarray, grid: Any, xy_robot: np.ndarray, radius: float) -> float | None:
    """Max of ``prob`` (H, W) over the cells within ``radius`` of ``xy_robot`` (robot frame);
    None when that point is off the grid."""
    if not grid.in_bounds(grid.point_to_cell(np.asarray(xy_robot)[None]))[0]:
        return None
    c = grid.cell_centers()
    near = (c[..., 0] - xy_robot[0]) ** 2 + (c[..., 1] - xy_robot[1]) ** 2 <= radius ** 2
    return float(prob[near].max()) if near.any() else float(prob[tuple(grid.point_to_cell(np.asarray(xy_robot)[None])[0])])
