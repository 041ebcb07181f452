"""Dataset collection: drive the robot through the registered scenarios and their variants.

A goal-seeking controller plus randomized behaviour (:class:`RandomizedDriver`) produces
ego-motion with turning, stops, speed changes and detours toward random goals, among
pedestrians walking in every direction. Episodes are assigned to splits by seed (disjoint
seed ranges), and the test split holds scenario variants (crowd sizes and speeds) that the
training split never sees. Deterministic for a seed.

The crowd setting (``crowd_model``, ``robot_interaction``: see ``docs/crowd.md``) applies to
every episode and is recorded in ``meta.json`` under ``"crowd"``; the default is the
invisible-crowd social-force setting the shipped LDM was trained on.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from forte_gym.geometry import inverse_transform_points, wrap_angle

# (name, gymnasium.make kwargs); None values mean "the scenario's default".
TRAIN_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("default", {}),
    ("sparse", {"n_pedestrians": 3}),
    ("dense", {"n_pedestrians": 10}),
    ("slow", {"ped_speed_range": (0.4, 0.8)}),
    ("fast", {"ped_speed_range": (0.9, 1.3)}),
    ("dense-fast", {"n_pedestrians": 10, "ped_speed_range": (0.9, 1.3)}),
)
TEST_HELDOUT_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("heldout-crowd14", {"n_pedestrians": 14}),
    ("heldout-crowd6-brisk", {"n_pedestrians": 6, "ped_speed_range": (1.3, 1.6)}),
    ("heldout-stroll", {"n_pedestrians": 8, "ped_speed_range": (0.3, 0.5)}),
)
SPLIT_SEED_OFFSET = {"train": 0, "val": 1_000_000, "test": 2_000_000}


@dataclass(frozen=True)
class CollectConfig:
    """What ``forte-gym collect`` collects."""

    seed: int = 0
    frames: dict[str, int] = field(default_factory=lambda: {"train": 67000, "val": 11000, "test": 17000})
    env_ids: tuple[str, ...] = ()  # () = every registered id
    max_episode_frames: int = 600  # frames (60 s at 10 Hz)
    min_episode_frames: int = 20  # frames; shorter episodes (early collisions) are dropped
    heldout_test_fraction: float = 0.5  # share of test episodes on held-out variants
    crowd_model: str = "social_force"  # env kwarg of every episode: "social_force" or "pedsim"
    robot_interaction: str = "invisible"  # env kwarg of every episode: "invisible", "visible", "partial"

    def __post_init__(self) -> None:
        from forte_gym.config import ConfigError
        from forte_gym.sim.crowd import CROWD_MODELS, ROBOT_INTERACTIONS

        for name, options in (("crowd_model", CROWD_MODELS), ("robot_interaction", ROBOT_INTERACTIONS)):
            if getattr(self, name) not in options:
                raise ConfigError(f"CollectConfig.{name} must be one of {options}, got {getattr(self, name)!r}")

    def crowd(self) -> dict[str, str]:
        """The crowd setting as env kwargs (given to every episode)."""
        return {"crowd_model": self.crowd_model, "robot_interaction": self.robot_interaction}

    @staticmethod
    def small(seed: int = 0) -> CollectConfig:
        return CollectConfig(seed=seed, frames={"train": 3000, "val": 600, "test": 900}, max_episode_frames=300)


@dataclass(frozen=True)
class DriverParams:
    """Randomized behaviour on top of the goal-seeking controller (probabilities per step)."""

    p_stop: float = 0.015  # start a stop
    stop_steps: tuple[int, int] = (5, 25)  # steps
    p_turn: float = 0.015  # start a turn on the spot / in an arc
    turn_steps: tuple[int, int] = (5, 20)  # steps
    turn_omega: tuple[float, float] = (0.5, 1.4)  # rad/s
    p_detour: float = 0.01  # start heading to a random goal
    detour_steps: tuple[int, int] = (15, 50)  # steps
    detour_dist: tuple[float, float] = (1.5, 5.0)  # m from the robot
    p_speed: float = 0.03  # redraw the speed scale
    speed_scale: tuple[float, float] = (0.35, 1.0)  # multiplies the controller's v
    p_reverse: float = 0.003  # back up briefly
    reverse_steps: tuple[int, int] = (3, 8)  # steps


class _FallbackController:
    """Proportional heading controller toward obs["goal"] (used if the sim's is unavailable)."""

    def __init__(self, v_max: float = 0.5, omega_max: float = 1.5) -> None:
        self.v_max, self.omega_max = v_max, omega_max

    def predict(self, obs: dict[str, np.ndarray], state=None, episode_start=None, deterministic=True):
        g = np.asarray(obs["goal"], dtype=np.float64)
        ang = float(np.arctan2(g[1], g[0]))
        v = self.v_max * max(0.0, np.cos(ang)) * min(1.0, float(np.hypot(*g)))
        return np.array([v, np.clip(1.5 * ang, -self.omega_max, self.omega_max)], np.float32), state


def make_controller() -> Any:
    try:
        from forte_gym.sim.controllers import GoalSeekingController

        return GoalSeekingController()
    except ImportError:  # pragma: no cover - only before the sim lands
        return _FallbackController()


class RandomizedDriver:
    """Goal seeking with random stops, turns, detours, reversing and speed changes."""

    def __init__(self, controller: Any, rng: np.random.Generator, action_low: np.ndarray,
                 action_high: np.ndarray, params: DriverParams = DriverParams()) -> None:
        self.ctrl, self.rng, self.p = controller, rng, params
        self.low, self.high = np.asarray(action_low, np.float64), np.asarray(action_high, np.float64)
        self.reset()

    def reset(self) -> None:
        self.mode, self.left, self.scale = "seek", 0, 1.0
        self.omega, self.detour_goal = 0.0, None

    def _steps(self, lohi: tuple[int, int]) -> int:
        return int(self.rng.integers(lohi[0], lohi[1] + 1))

    def act(self, obs: dict[str, np.ndarray], pose: np.ndarray) -> np.ndarray:
        p, r = self.p, self.rng
        if r.random() < p.p_speed:
            self.scale = float(r.uniform(*p.speed_scale))
        if self.mode == "seek":
            u = r.random()
            if u < p.p_stop:
                self.mode, self.left = "stop", self._steps(p.stop_steps)
            elif u < p.p_stop + p.p_turn:
                self.mode, self.left = "turn", self._steps(p.turn_steps)
                self.omega = float(r.choice([-1.0, 1.0]) * r.uniform(*p.turn_omega))
                self.turn_v = float(r.uniform(0.0, 0.25))
            elif u < p.p_stop + p.p_turn + p.p_detour:
                self.mode, self.left = "detour", self._steps(p.detour_steps)
                a, d = r.uniform(-np.pi, np.pi), r.uniform(*p.detour_dist)
                self.detour_goal = pose[:2] + d * np.array([np.cos(pose[2] + a), np.sin(pose[2] + a)])
            elif u < p.p_stop + p.p_turn + p.p_detour + p.p_reverse:
                self.mode, self.left = "reverse", self._steps(p.reverse_steps)
        if self.mode == "stop":
            a = np.zeros(2)
        elif self.mode == "turn":
            a = np.array([self.turn_v, self.omega])
        elif self.mode == "reverse":
            a = np.array([self.low[0], 0.0])
        else:
            o = obs
            if self.mode == "detour":
                o = dict(obs)
                o["goal"] = inverse_transform_points(pose, self.detour_goal[None])[0].astype(np.float32)
            a, _ = self.ctrl.predict(o, deterministic=True)
            a = np.asarray(a, np.float64).reshape(2) * np.array([self.scale, 1.0])
        if self.mode != "seek":
            self.left -= 1
            if self.left <= 0:
                self.mode = "seek"
        return np.clip(a, self.low, self.high).astype(np.float32)


def plan_episodes(cfg: CollectConfig, env_ids: tuple[str, ...], split: str, n: int) -> list[dict[str, Any]]:
    """The first n episode specs of a split (env id, variant, seed), deterministic for cfg.seed."""
    rng = np.random.default_rng([cfg.seed, SPLIT_SEED_OFFSET[split] // 1_000_000])
    specs = []
    for i in range(n):
        env_id = env_ids[i % len(env_ids)]
        if split == "test" and rng.random() < cfg.heldout_test_fraction:
            name, kw = TEST_HELDOUT_VARIANTS[int(rng.integers(len(TEST_HELDOUT_VARIANTS)))]
        else:
            name, kw = TRAIN_VARIANTS[int(rng.integers(len(TRAIN_VARIANTS)))]
        seed = cfg.seed * 10_000_000 + SPLIT_SEED_OFFSET[split] + i
        specs.append(dict(env_id=env_id, variant=name, kwargs=kw, seed=int(seed), crowd=cfg.crowd()))
    return specs


def run_episode(spec: dict[str, Any], max_frames: int, driver_params: DriverParams = DriverParams()):
    """Roll out one episode; returns (scans (N, n), poses (N, 3), velocities (N, 2), outcome)."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.rollout import rollout

    env = gym.make(spec["env_id"], **{**spec["kwargs"], **spec.get("crowd", {})})
    try:
        u = env.unwrapped
        rng = np.random.default_rng(spec["seed"] + 7)
        driver = RandomizedDriver(make_controller(), rng, env.action_space.low, env.action_space.high, driver_params)
        scans, poses, vels = [], [], []

        def frame(obs, env) -> None:  # the frame the driver acts on, with its odometry pose
            scans.append(np.asarray(obs["scan"], np.float32))
            poses.append(np.asarray(getattr(u, "odom_pose", obs["pose"]), dtype=np.float64))
            vels.append(np.asarray(obs["velocity"], np.float64))

        ro = rollout(env, lambda obs: driver.act(obs, poses[-1]), spec["seed"], max_steps=max_frames,
                     before_step=frame, record=False)
        outcome = ro.outcome if ro.ended else "max_frames"
        poses_a = np.stack(poses)
        poses_a[:, 2] = wrap_angle(poses_a[:, 2])
        return np.stack(scans), poses_a, np.stack(vels), outcome
    finally:
        env.close()


def _episode_job(args: tuple) -> tuple:
    spec, max_frames = args
    return (spec, *run_episode(spec, max_frames))


def collect(out: str, cfg: CollectConfig, workers: int = 1, overwrite: bool = False, progress: bool = True) -> dict[str, int]:
    """Collect a dataset into ``out`` (OGM-Turtlebot2 layout); returns frames per split."""
    from forte_gym.data.layout import SPLITS, DatasetWriter

    if not cfg.env_ids:
        from forte_gym.registration import ENV_IDS

        env_ids = tuple(ENV_IDS)
    else:
        env_ids = tuple(cfg.env_ids)
    writer = DatasetWriter(out, overwrite=overwrite)
    outcomes: dict[str, int] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(cfg.frames[s] for s in SPLITS), desc="collect", unit="frame")
    pool = None
    if workers > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(workers)
    try:
        for split in SPLITS:
            target, done, planned = cfg.frames[split], 0, 0
            batch = max(1, workers) * 2
            while done < target:
                specs = plan_episodes(cfg, env_ids, split, planned + batch)[planned:]
                planned += batch
                jobs = [(s, cfg.max_episode_frames) for s in specs]
                results = pool.imap(_episode_job, jobs) if pool else map(_episode_job, jobs)
                for spec, scans, poses, vels, outcome in results:  # in episode order: deterministic
                    if done >= target:
                        continue
                    if len(scans) < cfg.min_episode_frames:
                        continue
                    take = min(len(scans), target - done)
                    if take < cfg.min_episode_frames:
                        take = len(scans)
                    writer.add_episode(split, scans[:take], poses[:take], vels[:take],
                                       scenario=spec["env_id"], seed=spec["seed"], variant=spec["variant"])
                    done += take
                    outcomes[outcome] = outcomes.get(outcome, 0) + 1
                    if bar is not None:
                        bar.update(take)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        if bar is not None:
            bar.close()
    meta = dict(config={**asdict(cfg), "env_ids": list(env_ids)}, driver=asdict(DriverParams()),
                train_variants=[v[0] for v in TRAIN_VARIANTS], test_heldout_variants=[v[0] for v in TEST_HELDOUT_VARIANTS],
                outcomes=outcomes, dt=0.1, layout="OGM-Turtlebot2", crowd=cfg.crowd())
    writer.close(meta)
    return writer.counts()
