"""Dataset collection: determinism, split hygiene, randomized behaviour."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.data import read_split
from forte_gym.data.collect import (
    TEST_HELDOUT_VARIANTS,
    TRAIN_VARIANTS,
    CollectConfig,
    DriverParams,
    RandomizedDriver,
    collect,
    plan_episodes,
)

FRAMES = {"train": 160, "val": 60, "test": 90}
ENVS = ("ForteCorridor-v0", "ForteScenario3-v0")


def _cfg(seed):
    return CollectConfig(seed=seed, frames=FRAMES, env_ids=ENVS, max_episode_frames=60)


def _dump(root):
    out = {}
    for s in ("train", "val", "test"):
        sp = read_split(root, s)
        out[s] = (sp.scans, sp.positions, sp.velocities, sp.episodes, sp.episode_info)
    return out


def test_collection_is_deterministic_for_a_seed(tmp_path):
    a = collect(tmp_path / "a", _cfg(4), progress=False)
    b = collect(tmp_path / "b", _cfg(4), progress=False)
    assert a == b == FRAMES
    for s in FRAMES:  # the published layout: one list per modality folder, as TempleRAIL's reader opens it
        lists = [(tmp_path / "a" / s / m / f"{s}.txt").read_text() for m in ("scans", "positions", "velocities")]
        assert lists[0] == lists[1] == lists[2] and len(lists[0].splitlines()) == FRAMES[s]
    da, db = _dump(tmp_path / "a"), _dump(tmp_path / "b")
    for s in da:
        for x, y in zip(da[s][:4], db[s][:4]):
            np.testing.assert_array_equal(x, y)
        assert da[s][4] == db[s][4]
    collect(tmp_path / "c", _cfg(5), progress=False)
    dc = _dump(tmp_path / "c")
    assert not np.array_equal(dc["train"][0][:50], da["train"][0][:50])


def test_splits_are_disjoint_by_seed_and_test_has_unseen_variants():
    cfg = CollectConfig(seed=1, env_ids=ENVS)
    plans = {s: plan_episodes(cfg, ENVS, s, 200) for s in ("train", "val", "test")}
    seeds = {s: {p["seed"] for p in v} for s, v in plans.items()}
    assert not (seeds["train"] & seeds["val"]) and not (seeds["train"] & seeds["test"]) and not (seeds["val"] & seeds["test"])
    train_names = {p["variant"] for p in plans["train"] + plans["val"]}
    held = {v[0] for v in TEST_HELDOUT_VARIANTS}
    assert train_names <= {v[0] for v in TRAIN_VARIANTS} and not (train_names & held)
    assert {p["variant"] for p in plans["test"]} & held
    heldout_kwargs = [v[1] for v in TEST_HELDOUT_VARIANTS]
    assert all(kw not in [v[1] for v in TRAIN_VARIANTS] for kw in heldout_kwargs)


def test_randomized_driver_stops_turns_and_seeks():
    class Ctrl:
        def predict(self, obs, deterministic=True):
            return np.array([0.5, 0.0], np.float32), None

    drv = RandomizedDriver(Ctrl(), np.random.default_rng(0), np.array([-0.2, -1.5]), np.array([0.5, 1.5]),
                           DriverParams(p_stop=0.05, p_turn=0.05, p_detour=0.05, p_reverse=0.02))
    obs = {"goal": np.array([5.0, 0.0], np.float32)}
    acts = np.array([drv.act(obs, np.zeros(3)) for _ in range(2000)])
    assert (np.abs(acts).sum(1) == 0).mean() > 0.05  # stops
    assert (np.abs(acts[:, 1]) > 0.4).mean() > 0.05  # turns
    assert (acts[:, 0] < 0).any()  # reversing
    lo, hi = np.float32([-0.2, -1.5]), np.float32([0.5, 1.5])
    assert (acts >= lo).all() and (acts <= hi).all()


def test_collect_command_line(tmp_path, capfd):
    from forte_gym.cli import main

    out = tmp_path / "cli"
    assert main(["collect", "--out", str(out), "--small", "--frames", "60,30,30", "--envs", "ForteScenario2-v0",
                 "--no-progress"]) == 0
    assert "frame/s" not in capfd.readouterr().err  # no tqdm bar
    for s, n in (("train", 60), ("val", 30), ("test", 30)):
        assert len(read_split(out, s).scans) == n
    import json

    meta = json.loads((out / "meta.json").read_text())
    assert meta["frames"] == {"train": 60, "val": 30, "test": 30} and meta["layout"] == "OGM-Turtlebot2"
    from forte_gym.spec import DEFAULT_SENSOR

    assert meta["sensor"] == {"n_beams": 1080, "fov_deg": 270.0, "max_range": 20.0, "noise_std": DEFAULT_SENSOR.noise_std}


def test_collect_takes_and_records_the_crowd_setting(tmp_path):
    import json

    from forte_gym.cli import main
    from forte_gym.commands import collect as collect_cmd
    from forte_gym.config import ConfigError
    from forte_gym.sim.crowd import CROWD_MODELS, ROBOT_INTERACTIONS

    assert collect_cmd.CROWD_MODELS == CROWD_MODELS and collect_cmd.ROBOT_INTERACTIONS == ROBOT_INTERACTIONS
    args = ["--small", "--frames", "40,20,20", "--envs", "ForteScenario2-v0", "--no-progress"]
    assert main(["collect", "--out", str(tmp_path / "default"), *args]) == 0
    assert main(["collect", "--out", str(tmp_path / "pedsim"), *args, "--crowd-model", "pedsim",
                 "--robot-interaction", "visible"]) == 0
    meta = {k: json.loads((tmp_path / k / "meta.json").read_text()) for k in ("default", "pedsim")}
    assert meta["default"]["crowd"] == {"crowd_model": "social_force", "robot_interaction": "invisible"}
    assert meta["pedsim"]["crowd"] == {"crowd_model": "pedsim", "robot_interaction": "visible"}
    assert meta["pedsim"]["config"]["crowd_model"] == "pedsim"
    # the setting reached the episodes: same seeds and driver, another crowd
    a, b = read_split(tmp_path / "default", "train"), read_split(tmp_path / "pedsim", "train")
    assert not np.array_equal(a.scans[:40], b.scans[:40])
    with pytest.raises(ConfigError, match="CollectConfig.robot_interaction"):
        CollectConfig(robot_interaction="seen")
    assert all(s["crowd"] == {"crowd_model": "pedsim", "robot_interaction": "partial"}
               for s in plan_episodes(CollectConfig(crowd_model="pedsim", robot_interaction="partial"), ENVS,
                                      "train", 5))
