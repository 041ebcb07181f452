"""Why did a FORTE episode fail? A missed walker, a late forecast, or a phantom that blocked.

``trace_episode`` reruns one episode of a FORTE policy and, cycle by cycle, keeps the forecast
the planners read (the policy's own, aged as they read it, in the current robot frame) beside
the true future occupancy (the privileged oracle on the same history, the same grid). It then
names the failure:

* a **pedestrian collision** at step T with walker j is classed by the earliest *lead* L
  (steps before T) at which a forecast showed j's footprint at its collision position in its
  layer L: ``"seen"`` when some forecast made at least ``lead_min`` steps (0.3 s) ahead
  covered it (the forecast was right; the planner did not get out of the way), ``"late"``
  when only forecasts made closer than that did, ``"off-grid"`` when none did and the spot
  lay outside the grids of the last forecasts before the contact (beside or behind the robot
  on the forward grid), and ``"missed"`` when none did although the spot was on their grid
  (a false negative);
* along every episode, **phantom blocking**: the seconds the robot stood (|v| < 0.05 m/s)
  while the forecast marked cells in its way (the corridor ``reach`` m ahead, its width plus
  a margin, layers 1-5) that the truth left free (not within one cell of a true occupied
  cell) and the truth had nothing in that corridor; a timeout with at least
  ``phantom_timeout_s`` of it is classed ``"phantom"``.

* with ``compare`` predictors, **conflict coverage**: for every instant t + k (k = 1 .. tau) at
  which a walker comes within ``conflict_margin`` (0.3 m) of the robot's footprint at the
  position the robot actually had then, the probability that each forecast made at t gave that
  walker's true footprint in its layer k (the max over the footprint; the planners' forecast
  and each compared predictor's, all on the same history and grid). A collision's class reads
  one spot; this reads every close pass of a drive, so it says which forecast showed the walkers
  the robot actually had to get out of the way of, and how far ahead (``coverage_summary``).

The class names are what issue 25 asks to count (false negative, false positive of the
per-cell max, late forecast). ``classify_collision`` is the pure rule, tested on hand-made
coverage.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["EpisodeTrace", "Conflict", "classify_collision", "conflicts_of_drive", "coverage_summary", "trace_episode",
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
                ps = {name: _footprint_max(np.asarray(f[k - 1], dtype=np.float32), grid, xy,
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


def _corridor(grid: Any, reach: float, half_width: float) -> np.ndarray:
    """(H, W) bool: the cells ahead of the robot (x in (0, reach], |y| <= half_width) in ``grid``."""
    c = grid.cell_centers()
    return (c[..., 0] > 0) & (c[..., 0] <= reach) & (np.abs(c[..., 1]) <= half_width)


def _footprint_max(prob: np.ndarray, grid: Any, xy_robot: np.ndarray, radius: float) -> float | None:
    """Max of ``prob`` (H, W) over the cells within ``radius`` of ``xy_robot`` (robot frame);
    None when that point is off the grid."""
    if not grid.in_bounds(grid.point_to_cell(np.asarray(xy_robot)[None]))[0]:
        return None
    c = grid.cell_centers()
    near = (c[..., 0] - xy_robot[0]) ** 2 + (c[..., 1] - xy_robot[1]) ** 2 <= radius ** 2
    return float(prob[near].max()) if near.any() else float(prob[tuple(grid.point_to_cell(np.asarray(xy_robot)[None])[0])])


def trace_episode(policy: Any, env: Any, seed: int, threshold: float = 0.5, lead_min: int = 3,
                  reach: float = 1.0, phantom_timeout_s: float = 3.0, compare: Mapping[str, Any] | None = None,
                  conflict_margin: float = 0.3) -> EpisodeTrace:
    """Run ``policy`` (a ``FortePolicy``) on ``env`` from ``env.reset(seed=seed)`` and trace it
    (module docstring). The oracle runs beside it on the same history and grid. ``compare``
    (name -> predictor on the policy's forecast grid, attached to nothing yet) adds the conflict
    coverage of the planners' forecast (named after the policy's predictor) and of each of them."""
    import torch
    from scipy import ndimage

    from forte_gym.geometry import inverse_transform_points
    from forte_gym.mapping.history import HistoryBuffer
    from forte_gym.mapping.transform import transform_grids
    from forte_gym.prediction.base import make_predictor
    from forte_gym.rollout import rollout
    from policies.forte import FORECAST_GRIDS, aged_forecast, fit_horizon

    cfg = policy.config
    grid = FORECAST_GRIDS[cfg.forecast_grid]
    oracle = make_predictor("oracle", tau=cfg.tau, grid=grid)
    policy.attach_env(env)
    oracle.attach_env(env)
    compare = dict(compare or {})
    for pred in compare.values():
        if hasattr(pred, "attach_env"):
            pred.attach_env(env)
    generator = torch.Generator().manual_seed(int(seed))
    drive: list[tuple[np.ndarray, dict[str, np.ndarray]] | None] = []  # with compare: every forecast of the drive
    dt = float(policy.dt)
    robot_r = float(policy.robot.radius)
    ahead = _corridor(grid, reach, robot_r + 0.1)
    recent: deque = deque(maxlen=cfg.tau)  # (pose at t, the planners' forecast in F_t)
    stats = {"phantom": 0, "standing": 0}
    hist = HistoryBuffer(max(cfg.tau, 10), dt, policy.sensor)
    now: dict[str, Any] = {}

    def before(obs, env) -> None:  # the env at time t: the oracle's true future from here
        hist.push(obs["scan"], obs["pose"], obs["velocity"])
        now["pose"] = pose = np.asarray(obs["pose"], dtype=np.float64)
        tf = fit_horizon(oracle.forecast(hist.as_history(), n_samples=1), cfg.tau)
        now["truth"] = transform_grids(tf.probs, tf.frames, pose, grid) >= 0.5
        now["side"] = {}
        for name, pred in compare.items():
            f = fit_horizon(pred.forecast(hist.as_history(), n_samples=cfg.n_samples, generator=generator), cfg.tau)
            now["side"][name] = transform_grids(f.probs, f.frames, pose, grid).astype(np.float16)

    def after(obs, action, reward, info) -> None:  # the forecast the planners read at time t
        st = policy._state(0)
        if st.forecast is None:
            if compare:
                drive.append(None)
            return
        probs, frames = aged_forecast(st.forecast, st.forecast_age - 1)
        fc = transform_grids(probs, frames, now["pose"], grid)
        recent.append((now["pose"], fc))
        if compare:
            drive.append((now["pose"], {policy.predictor_name: fc.astype(np.float16), **now["side"]}))
        truth = now["truth"]
        free = ~ndimage.binary_dilation(truth, structure=np.ones((1, 3, 3), bool))
        phantom = bool(((fc[:5] >= threshold) & free[:5] & ahead[None]).any())
        truly = bool((truth[:5] & ahead[None]).any())
        standing = abs(float(obs["velocity"][0])) < 0.05
        stats["standing"] += standing
        stats["phantom"] += standing and phantom and not truly

    hist.reset()
    ro = rollout(env, policy, seed, before_step=before, on_step=after)
    failure, covered = None, {}
    if ro.outcome == "collision_pedestrian" and len(ro.humans):
        hum = ro.humans[-1]  # the walkers at the collision (after step T)
        d = np.linalg.norm(hum[:, :2] - ro.xy[-1], axis=1) - hum[:, 4]
        j = int(np.argmin(d))
        spot, r_j = hum[j, :2], float(hum[j, 4])
        for lead, (pose_t, fc_t) in enumerate(reversed(recent), start=1):
            if lead > len(fc_t):
                break
            p_local = inverse_transform_points(pose_t, spot[None])[0]
            m = _footprint_max(fc_t[lead - 1], grid, p_local, r_j + 0.5 * grid.resolution)
            covered[lead] = None if m is None else m >= threshold
        failure = classify_collision(covered, lead_min)
    elif ro.outcome == "timeout":
        failure = "phantom" if stats["phantom"] * dt >= phantom_timeout_s else "timeout"
    elif ro.outcome != "success":
        failure = ro.outcome
    conflicts = (conflicts_of_drive(drive, np.asarray(ro.xy), ro.humans, robot_r, grid, conflict_margin)
                 if compare else [])
    return EpisodeTrace(str(getattr(env.spec, "id", "")), int(seed), ro.outcome, failure, covered,
                        stats["phantom"] * dt, stats["standing"] * dt, ro.steps, conflicts)
