"""Known-answer episode ends, determinism, the privileged API, rendering and the controller."""
from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import forte_gym  # noqa: F401
from envs.base import ForteEnv, Scenario
from forte_gym.registration import ENV_IDS
from forte_gym.sim.controllers import GoalSeekingController
from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld, rectangle_segments


class LineScenario(Scenario):
    """Robot at (0, 0) facing +x; a wall at x = wall_x; goal at (goal_x, 0)."""

    name = "line"
    robot_start = (0.0, 0.0, 0.0)
    time_limit = 30.0

    def __init__(self, wall_x=5.0, goal=(20.0, 2.5), peds=()):
        self.wall_x, self.goal, self.peds = wall_x, goal, list(peds)
        self.n_pedestrians = len(self.peds)

    def build_world(self, p):
        return StaticWorld(rectangle_segments(-2.0, -3.0, self.wall_x, 3.0))

    def sample_pedestrians(self, rng, p):
        return list(self.peds)


def drive(env, action, max_steps=1000):
    for k in range(1, max_steps + 1):
        obs, r, term, trunc, info = env.step(np.asarray(action, np.float32))
        if term or trunc:
            return k, term, trunc, info
    raise AssertionError("episode did not end")


def test_straight_into_wall_collides_at_the_right_step():
    # instant acceleration: x(t) = 0.5 t. Contact when x >= 1.2 - 0.18 = 1.02 m, i.e. in step 21
    env = ForteEnv(scenario=LineScenario(wall_x=1.2), robot={"acc_v": 1e3, "acc_omega": 1e3})
    env.reset(seed=0)
    k, term, trunc, info = drive(env, [0.5, 0.0])
    assert (k, term, trunc, info["outcome"]) == (21, True, False, "collision_static")
    assert info["reward_terms"]["collision"] == -10.0
    # with the default smoother (1 m/s^2) the first 0.5 s cover 0.125 m less: still step 21,
    # since x(2.1 s) = 0.5 * 2.1 - 0.125 = 0.925 < 1.02 and x(2.3 s) = 1.025 -> step 23
    env = ForteEnv(scenario=LineScenario(wall_x=1.2))
    env.reset(seed=0)
    k, *_, info = drive(env, [0.5, 0.0])
    assert (k, info["outcome"]) == (23, "collision_static")


def test_reaching_the_goal_is_success():
    env = ForteEnv(scenario=LineScenario(goal=(2.02, 0.0)), robot={"acc_v": 1e3})
    env.reset(seed=0)
    k, term, _, info = drive(env, [0.5, 0.0])
    assert (k, term, info["outcome"], info["is_success"]) == (35, True, "success", True)  # 1.72 m at 0.05 m/step
    assert info["distance_to_goal"] <= 0.3
    assert info["reward_terms"]["success"] == 10.0


def test_waiting_times_out_at_the_limit():
    env = ForteEnv(scenario=LineScenario(), time_limit=2.5)
    env.reset(seed=0)
    k, term, trunc, info = drive(env, [0.0, 0.0])
    assert (k, term, trunc, info["outcome"], info["sim_time"]) == (25, False, True, "timeout", pytest.approx(2.5))
    # registered ids truncate at their scenario's limit, with the outcome set
    env = gym.make("ForteScenario2-v0", time_limit=0.5)
    env.reset(seed=0)
    assert env.unwrapped.max_steps == 5 and env.unwrapped.time_limit == 0.5
    k, term, trunc, info = drive(env, [0.0, 0.0])
    assert (k, term, trunc, info["outcome"]) == (5, False, True, "timeout")
    assert gym.make("ForteScenario2-v0").unwrapped.max_steps == 600


def test_pedestrian_walking_into_a_waiting_robot():
    walker = PedestrianSpec((3.0, 0.0), ((-1.5, 0.0),), speed=1.0, radius=0.25)
    env = ForteEnv(scenario=LineScenario(peds=[walker]))
    env.reset(seed=0)
    k, term, _, info = drive(env, [0.0, 0.0])
    assert term and info["outcome"] == "collision_pedestrian"
    assert 20 <= k <= 35  # 2.57 m to contact at ~1 m/s (after accelerating)
    assert info["min_dist_pedestrian"] <= 0.0


def test_discomfort_term():
    person = PedestrianSpec((1.0, 0.0), ((1.0, 0.0),), speed=1.0, radius=0.25, depart_time=1e9)
    env = ForteEnv(scenario=LineScenario(peds=[person]))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    gap = 1.0 - 0.25 - 0.18
    assert info["min_dist_pedestrian"] == pytest.approx(gap)
    assert info["reward_terms"]["discomfort"] == 0.0
    env = ForteEnv(scenario=LineScenario(peds=[person]), comfort_distance=0.7)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["reward_terms"]["discomfort"] == pytest.approx(-2.0 * (0.7 - gap))


def _rollout(env_id, seed, n, action_seed=123):
    env = gym.make(env_id)
    rng = np.random.default_rng(action_seed)
    lo, hi = env.action_space.low, env.action_space.high
    out = [env.reset(seed=seed)]
    for _ in range(n):
        a = rng.uniform(lo, hi).astype(np.float32)
        a[0] = abs(a[0]) * 0.6  # drive forward-ish so that the episodes last
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_bits(env_id):
    a = _rollout(env_id, 7, 150)
    b = _rollout(env_id, 7, 150)
    assert data_equivalence(a, b, exact=True)
    c = _rollout(env_id, 8, 5)
    assert not data_equivalence(a[:6], c[:6], exact=True)


def test_determinism_500_steps_and_reset_reproduces():
    a = _rollout("ForteCrowdedCorridor-v0", 11, 500)
    b = _rollout("ForteCrowdedCorridor-v0", 11, 500)
    assert data_equivalence(a, b, exact=True)
    env = gym.make("ForteScenario5-v0")
    first = env.reset(seed=4)
    for s in (1, 2):
        env.reset(seed=s)
        for _ in range(20):
            env.step(env.action_space.sample())
    assert data_equivalence(first, env.reset(seed=4), exact=True)


_DIGEST = """
import hashlib, numpy as np, gymnasium as gym, forte_gym
h = hashlib.sha256()
for env_id in ("ForteCorridor-v0", "ForteScenario6-v0"):
    env = gym.make(env_id)
    rng = np.random.default_rng(5)
    obs, _ = env.reset(seed=3)
    for _ in range(500):
        obs, r, te, tr, info = env.step(np.array([rng.uniform(0, 0.5), rng.uniform(-1.5, 1.5)], np.float32))
        for k in sorted(obs):
            h.update(np.ascontiguousarray(obs[k]).tobytes())
        h.update(np.float64(r).tobytes()); h.update(info["privileged_humans"].tobytes())
        h.update(str(sorted(info["reward_terms"].items())).encode())
        if te or tr:
            obs, _ = env.reset()
print(h.hexdigest())
"""


def test_determinism_across_processes():
    outs = {subprocess.run([sys.executable, "-c", _DIGEST], capture_output=True, text=True, check=True).stdout
            for _ in range(2)}
    assert len(outs) == 1 and len(outs.pop().strip()) == 64


@pytest.mark.parametrize("env_id", ["ForteCrowdedCorridor-v0", "ForteScenario6-v0"])
def test_privileged_futures_are_exact_and_do_not_disturb(env_id):
    env = gym.make(env_id, lidar={"noise_std": 0.0})
    env.reset(seed=2)
    u = env.unwrapped
    for _ in range(30):
        env.step(np.array([0.2, 0.0], np.float32))
    k = 10
    before = u.crowd.states().copy()
    fut = u.privileged_future_humans(k)
    poses = np.tile(u.robot_pose, (k, 1))
    poses[:, 0] += 0.1 * np.arange(1, k + 1)
    scans = u.privileged_future_scans(poses)
    assert fut.shape == (k, u.crowd.n, 5) and scans.shape == (k, 1080) and scans.dtype == np.float32
    assert np.array_equal(u.crowd.states(), before)  # episode not disturbed
    for j in range(k):
        _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))  # robot waits; pedestrians ignore it
        assert np.array_equal(u.crowd.states(), fut[j])
        circles = np.concatenate([u.static_circles, u.crowd.circles_array()])
        expect = u.lidar.cast(poses[j], u.static_segments, circles)[0]
        assert np.array_equal(scans[j], expect)
        if term or trunc:  # a pedestrian walked into the waiting robot: the crowd still completed the step
            break
    assert j >= 2


def test_rgb_array_render_and_overlay_hook():
    env = gym.make("ForteScenario3-v0", render_mode="rgb_array")
    env.reset(seed=0)
    u = env.unwrapped
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] % 16 == 0 and frame.shape[1] % 16 == 0
    calls = []

    def overlay(img, world_to_px):
        px = world_to_px(np.array([u.goal_world]))
        assert px.shape == (1, 2)
        c, r = np.round(px[0]).astype(int)
        img[r - 2:r + 3, c - 2:c + 3] = (0, 255, 0)
        calls.append(1)

    u.set_render_overlay(overlay)
    f2 = env.render()
    assert calls and (f2 != frame).any()
    c, r = np.round(u.world_to_px(u.goal_world[None])[0]).astype(int)
    assert tuple(f2[r, c]) == (0, 255, 0)
    u.set_render_overlay(None)
    assert np.array_equal(env.render(), frame)


def test_record_video_wrapper(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(gym.make("ForteCorridor-v0", render_mode="rgb_array"), str(tmp_path))
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.3, 0.0], np.float32))
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def test_human_render_without_display_warns(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check reads Linux's DISPLAY / WAYLAND_DISPLAY")
    env = gym.make("ForteCorridor-v0", render_mode="human")
    with pytest.warns(UserWarning, match="no display"):
        env.reset(seed=0)
    env.close()


def test_goal_seeking_controller_single_and_batched():
    env = gym.make("ForteCorridor-v0", n_pedestrians=0)
    obs, _ = env.reset(seed=0)
    ctrl = GoalSeekingController()
    a, state = ctrl.predict(obs)
    assert a.shape == (2,) and a.dtype == np.float32 and state is None
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    ab, _ = ctrl.predict(batch, episode_start=np.array([True, False]))
    assert ab.shape == (2, 2) and np.allclose(ab[0], a)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
        done = term or trunc
    assert info["outcome"] == "success" and info["sim_time"] < 25.0
    # brakes in front of an obstacle
    scan = np.full(1080, 20.0, np.float32)
    scan[500:580] = 0.4
    a, _ = ctrl.predict({"scan": scan, "goal": np.array([5.0, 0.0], np.float32)})
    assert a[0] == 0.0 and abs(a[1]) == pytest.approx(1.5)


def test_demo_command(tmp_path):
    from forte_gym.cli import main

    gif = tmp_path / "demo.gif"
    assert main(["demo", "--episodes", "1", "--gif", str(gif)]) == 0
    import imageio.v2 as imageio

    frame = imageio.mimread(gif)[0]
    env = gym.make("ForteCorridor-v0", render_mode="rgb_array")
    env.unwrapped.set_render_scale(64.0)
    env.reset(seed=0)
    bare = env.render()
    # 64 px/m: the 16 m corridor is over 1,000 px wide; the legend strip sits under the scene
    assert frame.shape[1] == bare.shape[1] >= 1000 and frame.shape[0] > bare.shape[0] + 40


def test_render_scale_and_legend():
    from policies.overlay import CLASS_COLORS, legend_strip

    env = gym.make("ForteCorridor-v0", render_mode="rgb_array")
    env.reset(seed=0)
    w40 = env.render().shape[1]
    env.unwrapped.set_render_scale(80.0)
    assert env.render().shape[1] >= 2 * w40 - 32  # twice the scale, margins and 16 px rounding aside
    with pytest.raises(ValueError, match="px_per_m"):
        env.unwrapped.set_render_scale(0.0)
    strip = legend_strip(1056, tau=20, dt=0.1)
    assert strip.shape[1] == 1056 and strip.dtype == np.uint8
    colours = {tuple(c) for c in strip.reshape(-1, 3)}
    for c in [(0, 180, 0), (30, 90, 255), (60, 60, 60), CLASS_COLORS[0]]:  # guidance path, local plan, OGM, a class
        assert c in colours, c
    assert len(legend_strip(400)) > len(strip)  # a narrower strip breaks into more lines


def test_render_scenarios_and_bench_commands(tmp_path, capsys):
    from forte_gym.cli import main

    assert main(["render-scenarios", "--out", str(tmp_path), "--ids", "ForteScenario1-v0", "--time", "0.5"]) == 0
    assert (tmp_path / "ForteScenario1-v0.png").exists()
    assert main(["bench", "env", "--steps", "50", "--repeats", "1", "--ids", "ForteCorridor-v0"]) == 0
    assert "ForteCorridor-v0" in capsys.readouterr().out


def _scripted_doorway(seed: int, wait_x: float, wait_until: float) -> str:
    """Drive along y = 0 at 0.5 m/s, standing still at x >= wait_x until t = wait_until."""
    env = gym.make("ForteScenario6-v0")
    env.reset(seed=seed)
    u = env.unwrapped
    while True:
        x, y, th = u.robot.pose
        if x > wait_x - 0.05 and u.sim_time < wait_until:
            a = np.zeros(2, np.float32)
        else:
            a = np.array([0.5, np.clip(-2.0 * y - 1.5 * th, -1.5, 1.5)], np.float32)
        _, _, te, tr, info = env.step(a)
        if te or tr:
            return info["outcome"]


def test_doorway_rewards_waiting_and_punishes_rushing():
    """Scenario 6's design claim: waiting 1.5 m short of the door until the stream has
    passed gets through, driving straight on meets the stream head-on."""
    seeds = range(4)
    assert [_scripted_doorway(s, 4.5, 20.0) for s in seeds] == ["success"] * 4
    assert all(_scripted_doorway(s, 4.5, 0.0).startswith("collision") for s in seeds)


def test_predict_bench_closed_loop_known_answers(capsys):
    """The oracle scores 1 on every figure; copy-last predicts no new occupancy."""
    from forte_gym.cli import main

    assert main(["predict-bench", "--closed-loop", "--methods", "oracle,copy-last", "--envs", "ForteScenario5-v0",
                 "--episodes", "1", "--steps", "40", "--every", "5", "--motion-thresholds", "0.5",
                 "--threads", "1"]) == 0
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.startswith(("oracle", "copy-last"))]
    rows = {ln[0]: ln for ln in lines if len(ln) > 10}  # name thr IoU(k=1 / 5 / 10) recall(...) precision(...)
    brier = {ln[0]: ln for ln in lines if len(ln) <= 10}  # name Brier Brier(k=1 / 5 / 10) ECE
    o, c = rows["oracle"], rows["copy-last"]
    assert [o[i] for i in (2, 4, 6, 9, 11, 14, 16)] == ["1.000"] * 7
    assert float(c[9]) < 0.05 and float(c[11]) < 0.05 and float(c[6]) < 1.0
    # the oracle's probabilities are its own truth up to the grid transform's interpolation at
    # the edges of occupied cells (the truth is thresholded): far below copy-last's Brier score
    assert 0.0 <= float(brier["oracle"][1]) < 0.5 * float(brier["copy-last"][1])
