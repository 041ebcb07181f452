"""Pictures of a run: every method's robot paths over each scene (PNG), and episode clips (GIF).

Path plots are made from the saved ``trajectories.jsonl``: per scenario, the static scene
(walls, pillars, start as a yellow disk, goal as a red cross) in world metres, and every
episode's path, one colour per method; successful episodes solid, failed ones dashed and
ended by a marker (x: collision, o: timeout). Clips rerun the chosen episodes (they are
deterministic, so a clip shows the episode of its CSV row) and draw each frame with the
env's renderer and the policy's ``draw_overlay``; they are written with imageio.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_paths", "FrameRecorder", "TrackRecorder", "plot_episode_still", "write_gif", "parse_clips",
           "END_MARKERS"]

END_MARKERS = {"collision_pedestrian": "x", "collision_static": "x", "timeout": "o"}


def _scene(env_id: str, env_kwargs: Mapping[str, Any]) -> Any:
    """The unwrapped env (static geometry, start, goal; no reset needed)."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)

    return gym.make(env_id, **env_kwargs).unwrapped


def _draw_scene(ax: Any, env: Any) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    segs = np.asarray(env.static_segments).reshape(-1, 2, 2)
    ax.add_collection(LineCollection(segs, colors="0.15", linewidths=2.0, zorder=1))
    for x, y, r in np.asarray(env.static_circles).reshape(-1, 3):
        ax.add_patch(Circle((x, y), r, facecolor="0.55", edgecolor="0.15", zorder=1))
    ax.add_patch(Circle(tuple(env.start_pose[:2]), 0.2, facecolor="gold", edgecolor="darkgoldenrod", zorder=4))
    ax.plot(*env.goal_world[:2], marker="x", color="red", markersize=12, mew=3, zorder=4)


def plot_paths(env_id: str, trajectories: Sequence[Mapping[str, Any]], methods: Sequence[str], path: Path,
               env_kwargs: Mapping[str, Any] | None = None) -> Path:
    """Write ``path`` (PNG): every trajectory of ``env_id`` (records with method, outcome, xy
    in m) over the scene, methods coloured in ``methods`` order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    env = _scene(env_id, env_kwargs or {})
    x0, y0, x1, y1 = env.world.bounds
    fig, ax = plt.subplots(figsize=(10.0, max(2.5, 10.0 * (y1 - y0) / max(x1 - x0, 1e-6)) + 1.0))
    _draw_scene(ax, env)
    colours = plt.get_cmap("tab10")
    handles = []
    for k, m in enumerate(methods):
        recs = [t for t in trajectories if t["method"] == m and t["env"] == env_id]
        if not recs:
            continue
        c = colours(k % 10)
        for t in recs:
            xy = np.asarray(t["xy"], dtype=np.float64).reshape(-1, 2)
            ok = t["outcome"] == "success"
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.2, alpha=0.65, ls="-" if ok else "--", zorder=2)
            if not ok:
                ax.plot(*xy[-1], marker=END_MARKERS.get(t["outcome"], "s"), color=c, mfc="none", ms=7, mew=1.5,
                        zorder=3)
        wins = sum(t["outcome"] == "success" for t in recs)
        handles.append(Line2D([], [], color=c, lw=2, label=f"{m} ({wins}/{len(recs)} success)"))
    handles += [Line2D([], [], color="0.3", ls="-", label="success"),
                Line2D([], [], color="0.3", ls="--", marker="x", mfc="none", label="collision (end)"),
                Line2D([], [], color="0.3", ls="--", marker="o", mfc="none", label="timeout (end)")]
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{env_id}: robot paths")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


class FrameRecorder:
    """``on_frame`` callback for :func:`~.episode.rollout` keeping every ``stride``-th rendered
    frame (H, W, 3) uint8 (only those are rendered, so long episodes stay small)."""

    def __init__(self, stride: int = 2) -> None:
        self.stride = max(1, int(stride))
        self.frames: list[np.ndarray] = []
        self._calls = 0

    def __call__(self, env: Any) -> None:
        if self._calls % self.stride == 0:
            self.frames.append(env.unwrapped.render_frame())
        self._calls += 1


class TrackRecorder:
    """``on_frame`` callback for :func:`~.episode.rollout` keeping the robot's and every
    pedestrian's position after the reset and after each step (no rendering): ``robot`` (T, 2),
    ``peds`` (T, N, 2), ``radius`` (N,) in world metres, T = steps + 1."""

    def __init__(self) -> None:
        self.robot: list[np.ndarray] = []
        self.peds: list[np.ndarray] = []
        self.radius = np.zeros(0)

    def __call__(self, env: Any) -> None:
        u = env.unwrapped
        self.robot.append(np.array(u.robot.pose[:2], dtype=np.float64))
        crowd = u.crowd
        self.peds.append(np.array(crowd.pos, dtype=np.float64).reshape(-1, 2) if crowd is not None else np.zeros((0, 2)))
        if crowd is not None:
            self.radius = np.asarray(crowd.radius, dtype=np.float64).reshape(-1)


def plot_episode_still(env_id: str, rec: TrackRecorder, outcome: str, title: str, path: Path, dt: float,
                       env_kwargs: Mapping[str, Any] | None = None, mark_every_s: float = 2.0,
                       window_s: tuple[float, float] | None = None) -> Path:
    """Write ``path`` (PNG): one episode over its scene, time as colour (viridis, 0 s dark to the
    end bright). The robot's path is a thick line; every pedestrian a thin track; robot and
    pedestrians are drawn as disks of their true radius every ``mark_every_s`` s and at the end,
    so positions at the same time share a colour. ``window_s``: (start, end) s of the episode to
    draw (None: all of it; the end is clipped to the episode's)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    env = _scene(env_id, env_kwargs or {})
    robot, peds = np.asarray(rec.robot), np.asarray(rec.peds)
    ended_at = (len(robot) - 1) * dt
    t0, n_end = 0, len(robot)
    if window_s is not None:
        t0 = min(len(robot) - 2, max(0, int(round(window_s[0] / dt))))
        n_end = max(t0 + 2, min(len(robot), int(round(window_s[1] / dt)) + 1))
        robot, peds = robot[:n_end], peds[:n_end]
    end_marker = outcome != "success" and n_end == len(rec.robot)  # the episode's end is drawn
    n_t = len(robot)
    t = np.arange(n_t) * dt
    norm = plt.Normalize(t[t0], max(t[-1], t[t0] + dt))
    cmap = plt.get_cmap("viridis")
    x0, y0, x1, y1 = env.world.bounds
    fig, ax = plt.subplots(figsize=(10.0, max(2.5, 10.0 * (y1 - y0) / max(x1 - x0, 1e-6)) + 1.0))
    _draw_scene(ax, env)
    r_robot = float(env.robot_spec.radius)
    step = max(1, int(round(mark_every_s / dt)))
    marks = sorted(set(range(t0, n_t, step)) | {n_t - 1})
    for j in range(peds.shape[1] if peds.ndim == 3 else 0):
        seg = np.stack([peds[t0:-1, j], peds[t0 + 1:, j]], 1)
        ax.add_collection(LineCollection(seg, colors=cmap(norm(t[t0 + 1:])), linewidths=0.8, alpha=0.6, zorder=2))
        for k in marks:
            ax.add_patch(Circle(tuple(peds[k, j]), float(rec.radius[j]), facecolor=cmap(norm(t[k])), edgecolor="none",
                                alpha=0.35 if k < n_t - 1 else 0.9, zorder=2))
    seg = np.stack([robot[t0:-1], robot[t0 + 1:]], 1)
    ax.add_collection(LineCollection(seg, colors=cmap(norm(t[t0 + 1:])), linewidths=3.0, zorder=3))
    for k in marks:
        ax.add_patch(Circle(tuple(robot[k]), r_robot, facecolor="none", edgecolor=cmap(norm(t[k])), lw=1.8, zorder=3))
    if end_marker:
        ax.plot(*robot[-1], marker=END_MARKERS.get(outcome, "s"), color="crimson", mfc="none", ms=14, mew=2.5, zorder=5)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, fraction=0.03, pad=0.01, label="time (s)")
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    shown = "" if window_s is None else f", {t[t0]:.0f}-{t[-1]:.0f} s shown"
    ax.set_title(f"{title}: {outcome} at {ended_at:.1f} s{shown} (robot thick, disks every {mark_every_s:g} s)",
                 fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def write_gif(frames: Sequence[np.ndarray], path: Path, seconds_per_frame: float) -> Path:
    """Write ``frames`` (H, W, 3) uint8 to the looping GIF ``path``, ``seconds_per_frame`` s each
    (stride x 0.1 s plays a clip recorded every stride-th control step at real time)."""
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, list(frames), duration=seconds_per_frame, loop=0)
    return path


def parse_clips(spec: str) -> list[tuple[str, str, int]]:
    """``"forte-dwa:ForteScenario1-v0:3,dwa-plain:ForteScenario1-v0:3"`` -> (method, env, seed)s."""
    out = []
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        parts = item.split(":")
        if len(parts) != 3 or not parts[2].lstrip("-").isdigit():
            raise SystemExit(f"--clips item {item!r} is not METHOD:ENV:SEED (e.g. forte-dwa:ForteScenario1-v0:3)")
        out.append((parts[0], parts[1], int(parts[2])))
    return out
