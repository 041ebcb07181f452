"""copy-last and oracle predictors, and the prediction benchmark command."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from forte_gym.data import DatasetWriter
from forte_gym.data.synthetic import cast_scan, synthetic_episode
from forte_gym.geometry import se2_compose, se2_relative
from forte_gym.mapping import align_scans, forte_prediction_frame, scans_to_ogm
from forte_gym.prediction.base import History, Predictor, make_predictor
from forte_gym.prediction.simple import CopyLastPredictor, OraclePredictor


def _history(seed=0):
    s, p, v = synthetic_episode(np.random.default_rng(seed), 10)
    return History(s, p, v)


def test_copy_last_repeats_last_scan_in_forte_frame():
    h = _history()
    pred = make_predictor("copy-last")
    assert isinstance(pred, Predictor) and pred.name == "copy-last"
    fc = pred.forecast(h)
    frame = forte_prediction_frame(h.poses, h.velocities)
    assert fc.probs.shape == (10, 64, 64) and fc.probs.dtype == np.float32
    np.testing.assert_allclose(fc.frames, np.tile(frame, (10, 1)))
    last = align_scans(h.scans[-1:], h.poses[-1:], frame)[0]
    for k in range(10):
        np.testing.assert_array_equal(fc.probs[k], last)


class FakeEnv:
    """Stands in for a Forte env: a wall and a walking disc; its true pose differs from odometry."""

    def __init__(self):
        self.unwrapped = self
        self.robot_pose = np.array([1.0, 0.5, 0.2])
        self.calls = []

    def privileged_future_scans(self, poses):
        self.calls.append(np.array(poses))
        return np.stack([cast_scan(p, np.array([[4.0, -5, 4.0, 5]]), np.array([[3.0, -1 + 0.1 * (j + 1), 0.2]]))
                         for j, p in enumerate(poses)])


def test_oracle_casts_from_the_forte_frame():
    h = _history(1)
    odom_last = h.poses[-1]
    env = FakeEnv()
    env.robot_pose = np.array([5.0, -2.0, 0.7])  # true pose differs from the odometry pose
    pred = make_predictor("oracle")
    with pytest.raises(RuntimeError):
        pred.forecast(h)
    pred.attach_env(env)
    fc = pred.forecast(h)
    frame = forte_prediction_frame(h.poses, h.velocities)
    np.testing.assert_allclose(fc.frames, np.tile(frame, (10, 1)))
    cast_from = env.calls[0]
    assert cast_from.shape == (10, 3)
    delta = se2_relative(odom_last, frame)
    np.testing.assert_allclose(cast_from[0], se2_compose(env.robot_pose, delta), atol=1e-12)
    expected = scans_to_ogm(env.privileged_future_scans(cast_from))
    np.testing.assert_array_equal(fc.probs, expected)
    assert OraclePredictor(env=env).forecast(h).probs.shape == (10, 64, 64)


def _oracle_forecast(**env_kwargs) -> np.ndarray:
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.mapping import HistoryBuffer

    env = gym.make("ForteCrowdedCorridor-v0", **env_kwargs)
    try:
        obs, _ = env.reset(seed=0)
        buf = HistoryBuffer()
        for _ in range(10):
            buf.push(obs["scan"], obs["pose"], obs["velocity"])
            obs, *_ = env.step(np.array([0.3, 0.0], np.float32))
        buf.push(obs["scan"], obs["pose"], obs["velocity"])
        return OraclePredictor(env=env).forecast(buf.as_history()).probs
    finally:
        env.close()


def test_oracle_with_the_real_env_moves_only_the_pedestrians():
    """Known answers: every layer is cast from the one frame F^_{t+1}, so without pedestrians
    the ten layers are identical (the walls); with them the layers differ, and the cells that
    are occupied in every layer are the empty corridor's walls (up to walkers that barely move)."""
    empty = _oracle_forecast(n_pedestrians=0)
    assert empty.shape == (10, 64, 64) and empty.sum() > 0
    assert all(np.array_equal(empty[0], layer) for layer in empty[1:])
    crowd = _oracle_forecast()
    assert not all(np.array_equal(crowd[0], layer) for layer in crowd[1:])
    walls = np.logical_and.reduce(crowd >= 0.5)
    assert (walls & ~(empty[0] >= 0.5)).sum() <= 0.1 * walls.sum()  # walls, up to walkers that barely move


def test_registry_and_unknown_name():
    assert isinstance(make_predictor("copy-last"), CopyLastPredictor)
    with pytest.raises(KeyError):
        make_predictor("no-such-predictor")


def _synthetic_dataset(root, seed: int, frames: int):
    """A dataset with one synthetic test episode of ``frames`` frames; returns its root."""
    w = DatasetWriter(root, overwrite=True)
    w.add_episode("test", *synthetic_episode(np.random.default_rng(seed), frames), scenario="synthetic")
    w.close()
    return root


def test_predict_bench_without_latency_calls_scores_only(tmp_path):
    """--latency-calls 0: the scores without the timed calls (latency None, not a crash)."""
    from forte_gym.cli import main

    data = _synthetic_dataset(tmp_path / "data", seed=3, frames=30)
    out = tmp_path / "run"
    assert main(["predict-bench", "--data", str(data), "--methods", "copy-last",
                 "--out", str(out), "--latency-calls", "0", "--max-windows", "4"]) == 0
    cl = json.loads((out / "results.json").read_text())["results"]["copy-last"]
    assert cl["latency_ms"] is None and len(cl["iou"]["mean"]) == 10


def test_predict_bench_writes_tables_and_figure(tmp_path):
    from forte_gym.cli import main

    data = _synthetic_dataset(tmp_path / "data", seed=2, frames=45)
    out = tmp_path / "run"
    rc = main(["predict-bench", "--data", str(data), "--methods", "copy-last,oracle",
               "--out", str(out), "--latency-calls", "100", "--max-windows", "8"])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    r = res["results"]
    assert r["oracle"]["iou"]["mean"] == [1.0] * 10 and r["oracle"]["latency_ms"] is None
    cl = r["copy-last"]
    assert len(cl["iou"]["mean"]) == 10 and 0 <= cl["iou"]["overall"] < 1
    assert cl["latency_ms"]["calls"] >= 100 and cl["latency_ms"]["p90"] >= cl["latency_ms"]["median"]
    assert res["config"]["n_samples"] == 8 and "torch_threads" in res["machine"]
    md = (out / "results.md").read_text()
    assert "IoU threshold 0.5" in md and "copy-last" in md and "N_s = 8" in md
    assert (out / "fig4.png").stat().st_size > 10_000
    # motion metrics: copy-last marks nothing away from o_t (recall 0, change IoU 0); the
    # dataset oracle is the truth (recall and precision 1 wherever something moved)
    for t in ("0.5", "0.2"):
        mc, mo = cl["motion"][t], r["oracle"]["motion"][t]
        assert all(v in (0.0, None) for v in mc["new_recall"] + mc["change_iou"])
        assert all(v in (1.0, None) for v in mo["new_recall"] + mo["new_precision"] + mo["change_iou"])
        assert any(v == 1.0 for v in mo["new_recall"])
    assert "New-cell recall" in md and "Change IoU" in md


def test_bench_mapping_runs(capsys):
    from forte_gym.cli import main

    assert main(["bench", "mapping", "--repeats", "5", "--loader-windows", "200", "--synthetic-frames", "60"]) == 0
    out = capsys.readouterr().out
    assert "static map" in out and "grid transform" in out and "windows/s" in out and "load avg" in out


@pytest.mark.slow
def test_predict_bench_workers_give_the_same_numbers(tmp_path):
    from forte_gym.cli import main

    rng = np.random.default_rng(3)
    w = DatasetWriter(tmp_path / "data", overwrite=True)
    for _ in range(2):
        w.add_episode("test", *synthetic_episode(rng, 80), scenario="synthetic")
    w.close()
    res = {}
    for k in (1, 2):
        out = tmp_path / f"run{k}"
        assert main(["predict-bench", "--data", str(tmp_path / "data"), "--methods", "copy-last",
                     "--out", str(out), "--workers", str(k), "--latency-calls", "100"]) == 0
        res[k] = json.loads((out / "results.json").read_text())["results"]["copy-last"]
    assert res[1]["n_windows"] == 122
    for m in ("iou", "ssim", "nmi"):
        assert res[1][m]["mean"] == res[2][m]["mean"]


def test_env_frames_agree_with_the_mapping_conventions():
    """With a steady command, F^_{t+1} is where the robot really is one step later: the
    oracle's step 1 (cast from F^_{t+1}) matches the next real scan, and the dataset-style
    ground truth (next scan at its true pose, in F^_{t+1}) matches too."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.mapping import HistoryBuffer
    from forte_gym.metrics import iou

    env = gym.make("ForteScenario3-v0", lidar={"noise_std": 0.0})
    try:
        obs, _ = env.reset(seed=1)
        buf = HistoryBuffer()
        act = np.array([0.3, 0.25], np.float32)
        for _ in range(25):  # reach the steady speed
            buf.push_obs(obs)
            obs, *_ = env.step(act)
        buf.push_obs(obs)
        h = buf.as_history()
        fc = OraclePredictor(env=env).forecast(h)
        obs2, *_ = env.step(act)
        nxt = scans_to_ogm(obs2["scan"][None])[0]
        assert iou(fc.probs[0], nxt) > 0.95
        gt = align_scans(obs2["scan"][None], np.asarray(obs2["pose"], np.float64)[None], fc.frames[0])[0]
        assert iou(gt, nxt) > 0.95
    finally:
        env.close()


def test_flow_forecast_continues_motion_and_keeps_static():
    """A 1 x 2 arc (as a LiDAR sees a pedestrian walking toward it) moving +1 row per step,
    and a static wall: layer k holds the arc k rows further on, the wall everywhere; an arc
    jumping farther than max_shift is left where it is."""
    from forte_gym.prediction.simple import flow_forecast

    T, H = 10, 64
    past = np.zeros((T, H, H), np.float32)
    static = np.zeros((H, H), np.float32)
    static[:, 50] = 1
    for t in range(T):
        past[t, 10 + t, 20:22] = 1  # row 10+t at time t
        past[t, :, 50] = 1
    fc = flow_forecast(past, static, tau=5, lag=3, max_shift_cells=4.0)
    assert fc.shape == (5, H, H) and fc.dtype == np.float32
    for k in range(1, 6):
        rows = np.flatnonzero(fc[k - 1][:, 20:22].any(axis=1))
        assert rows.tolist() == [10 + 9 + k]
        assert fc[k - 1][:, 50].all()
    fast = flow_forecast(past, static, tau=2, lag=3, max_shift_cells=2.0)  # 3 cells > 2: static
    assert np.flatnonzero(fast[1][:, 20:22].any(axis=1)).tolist() == [19]


@pytest.mark.parametrize("name", ["cv-flow", "cv-track"])
def test_no_learning_motion_predictor_is_registered_and_deterministic(name):
    import gymnasium as gym

    import forte_gym  # noqa: F401
    from forte_gym.mapping.history import HistoryBuffer

    env = gym.make("ForteScenario5-v0")
    obs, _ = env.reset(seed=0)
    hist = HistoryBuffer(10, 0.1)
    for _ in range(12):
        hist.push(obs["scan"], obs["pose"], obs["velocity"])
        obs, *_ = env.step(np.array([0.3, 0.0], np.float32))
    p = make_predictor(name)
    a, b = p.forecast(hist.as_history()), p.forecast(hist.as_history(), generator=torch.Generator())
    assert a.probs.shape == (10, 64, 64) and np.array_equal(a.probs, b.probs)
    assert np.allclose(a.frames, a.frames[0]) and a.n_samples == 1
