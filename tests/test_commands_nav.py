"""End-to-end runs of the commands behind the README's navigation and planning tables.

The eval-nav runs are tiny (2 methods x 2 scenarios x 2 episodes of at most 15 steps) and
share one run folder (the ``small_run`` fixture); resume, Ray and clip tests compare their
rows with it, leaving out only the wall-clock columns.
"""
from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from forte_gym.cli import main
from forte_gym.commands.eval_nav import CSV_FIELDS
from forte_gym.commands.nav.episode import TIMING_FIELDS, EpisodeTask, make_env
from forte_gym.commands.nav.progress import remaining_seconds
from forte_gym.commands.nav.protocol import PROTOCOL_SEEDS, config_differences, protocol_seeds
from forte_gym.metrics.navigation import pedestrian_distances
from forte_gym.rollout import rollout
from policies import registry as nav_methods

METHODS, ENVS = "dwa-plain,forte-dwa", "ForteCorridor-v0,ForteScenario6-v0"
SMALL = ["--methods", METHODS, "--predictor", "copy-last", "--envs", ENVS, "--max-steps", "15",
         "--torch-threads", "1", "--no-progress"]
PNG_MAGIC, GIF_MAGIC = b"\x89PNG\r\n\x1a\n", (b"GIF87a", b"GIF89a")


def eval_nav(out, *extra: str) -> int:
    return main(["eval-nav", *SMALL, "--out", str(out), *extra])


def read_rows(folder) -> list[dict[str, str]]:
    with open(folder / "episodes.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == CSV_FIELDS
        return list(reader)


def stable(folder) -> tuple[dict, dict]:
    """The folder's rows without the wall-clock columns, and its robot paths, by (method, env, seed)."""
    rows = {(r["method"], r["env"], r["seed"]): {k: v for k, v in r.items() if k not in TIMING_FIELDS}
            for r in read_rows(folder)}
    records = (json.loads(line) for line in (folder / "trajectories.jsonl").read_text().splitlines())
    return rows, {(t["method"], t["env"], str(t["seed"])): t["xy"] for t in records}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval_nav") / "run"
    assert eval_nav(out, "--episodes", "2", "--workers", "1", "--plots",
                    "--clips", "forte-dwa:ForteScenario6-v0:1", "--stills", "forte-dwa:ForteScenario6-v0:1", "--still-window", "0:1") == 0
    return out


def test_eval_nav_writes_its_run_folder(small_run):
    out = small_run
    assert {p.name for p in out.iterdir()} >= {"config.json", "episodes.csv", "trajectories.jsonl", "summary.json",
                                               "table.md", "plots", "clips", "stills"}
    rows = read_rows(out)
    assert len(rows) == 2 * 2 * 2
    assert {(r["method"], r["env"], r["seed"]) for r in rows} == {
        (m, e, s) for m in ("dwa-plain", "forte-dwa") for e in ("ForteCorridor-v0", "ForteScenario6-v0")
        for s in ("0", "1")}
    for r in rows:  # 15 steps cannot reach either goal: capped episodes end as timeouts
        assert r["outcome"] == "timeout" and r["success"] == "0" and int(r["steps"]) == 15
        assert r["collision_type"] == "" and r["time_to_goal"] == ""
        assert 0 < float(r["path_length"]) <= 15 * 0.1 * 0.5 + 1e-6  # at most v_max * 1.5 s
        assert float(r["min_dist_static"]) > 0 and float(r["final_goal_dist"]) > 0
        assert float(r["personal_space_time"]) >= 0 and int(r["personal_space_intrusions"]) >= 0
        assert 0 < float(r["total_ms"]) and float(r["total_ms"]) <= float(r["total_p95_ms"]) + 1e-9
        assert float(r["total_mean_ms"]) > 0
    trajectories = [json.loads(line) for line in (out / "trajectories.jsonl").read_text().splitlines()]
    assert len(trajectories) == 8 and all(len(t["xy"]) == 16 for t in trajectories)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"dwa-plain", "forte-dwa"}
    fd = summary["methods"]["forte-dwa"]
    assert fd["mean_sr"] == 0.0 and fd["envs"]["ForteScenario6-v0"]["sr_ci95"] == pytest.approx([0.0, 65.76], abs=0.01)
    assert fd["overall"]["n"] == 4 and fd["overall"]["timeout_rate"] == 100.0
    assert fd["overall"]["compute"]["total"]["mean_ms"] > 0
    table = (out / "table.md").read_text()
    assert "| DWA | forte-dwa | 0 [0, 66] |" in table and "| dwa-plain |" in table and "S6 SR %" in table
    assert "personal space" in table and "| Method | prediction |" in table
    config = json.loads((out / "config.json").read_text())
    assert config["seeds"] == {"ForteCorridor-v0": [0, 1], "ForteScenario6-v0": [0, 1]}
    assert config["invocations"][0]["predictor"] == "copy-last" and config["max_steps"] == 15
    assert config["resolved"]["forte-dwa"]["predictor"] == "copy-last"
    assert config["resolved"]["dwa-plain"]["predictor"] == "none"


def test_eval_nav_plots_and_clips_are_valid_images(small_run):
    import imageio.v2 as imageio

    pngs = sorted((small_run / "plots").glob("*.png"))
    assert [p.name for p in pngs] == ["paths_ForteCorridor-v0.png", "paths_ForteScenario6-v0.png"]
    for p in pngs:
        assert p.read_bytes()[:8] == PNG_MAGIC
        assert imageio.imread(p).ndim == 3
    gif = small_run / "clips" / "forte-dwa_S6_s1.gif"
    assert gif.read_bytes()[:6] in GIF_MAGIC
    frames = imageio.mimread(gif)
    assert len(frames) == 8 and frames[0].ndim == 3  # 16 frames (reset + 15 steps), every 2nd


def test_eval_nav_still_is_a_png_and_its_tracks_are_the_envs(small_run):
    import gymnasium as gym
    import imageio.v2 as imageio

    from forte_gym.commands.nav.plots import TrackRecorder

    png = small_run / "stills" / "forte-dwa_S6_s1.png"
    assert png.read_bytes()[:8] == PNG_MAGIC and imageio.imread(png).ndim == 3
    env = gym.make("ForteScenario6-v0")
    rec = TrackRecorder()
    env.reset(seed=1)
    rec(env)
    for _ in range(3):
        env.step(np.array([0.5, 0.0], dtype=np.float32))
        rec(env)
    u = env.unwrapped
    robot, peds = np.asarray(rec.robot), np.asarray(rec.peds)
    assert robot.shape == (4, 2) and peds.shape == (4, u.crowd.n, 2) and rec.radius.shape == (u.crowd.n,)
    np.testing.assert_allclose(robot[0], u.start_pose[:2], atol=1e-9)
    np.testing.assert_allclose(robot[-1], u.robot.pose[:2])
    np.testing.assert_allclose(peds[-1], u.crowd.pos)
    assert np.linalg.norm(robot[-1] - robot[0]) > 0.05  # it moved forward, and the record with it


def test_eval_nav_rerun_skips_finished_episodes(small_run, tmp_path, capsys):
    out = tmp_path / "again"
    shutil.copytree(small_run, out)
    before = (out / "episodes.csv").read_text()
    assert eval_nav(out, "--episodes", "2") == 0
    assert "8 episode(s) done, 0 to run" in capsys.readouterr().out
    assert (out / "episodes.csv").read_text() == before


def test_eval_nav_interrupted_then_resumed_gives_the_uninterrupted_rows(small_run, tmp_path):
    out = tmp_path / "resumed"
    assert eval_nav(out, "--episodes", "1") == 0  # the part that finished before the "kill"
    with open(out / "episodes.csv", "a") as fh:
        fh.write("forte-dwa,ForteScenario6-v0,1,time")  # half a row, cut off by the kill
    assert eval_nav(out, "--episodes", "2", "--workers", "2") == 0
    assert len(read_rows(out)) == 8
    assert stable(out) == stable(small_run)


def test_eval_nav_refuses_to_resume_another_configuration(small_run, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(small_run, out)
    with pytest.raises(SystemExit, match="max_steps: 15 in the run folder, 20 now"):
        main(["eval-nav", *SMALL[:-5], "--max-steps", "20", "--episodes", "2", "--out", str(out), "--no-progress"])
    with pytest.raises(SystemExit, match=r"resolved\.forte-dwa\.predictor: 'copy-last' in the run folder, 'oracle'"):
        main(["eval-nav", "--methods", "forte-dwa", "--predictor", "oracle", "--envs", ENVS, "--max-steps", "15",
              "--episodes", "2", "--out", str(out), "--no-progress"])


@pytest.mark.skipif(not __import__("importlib").util.find_spec("ray"),
                    reason="the ray extra is not installed (pip install 'forte-gym[ray]')")
def test_eval_nav_ray_backend_gives_the_local_rows(small_run, tmp_path):
    out = tmp_path / "ray"
    assert eval_nav(out, "--episodes", "2", "--backend", "ray", "--workers", "2") == 0
    assert stable(out) == stable(small_run)


def test_eval_nav_rejects_unknown_methods_listing_the_valid_ones(tmp_path):
    with pytest.raises(SystemExit, match=r"unknown method\(s\) \['forte-nope'\]; valid methods: .*forte-dwa"):
        main(["eval-nav", "--methods", "forte-nope", "--envs", "ForteCorridor-v0", "--episodes", "1",
              "--out", str(tmp_path / "x"), "--no-progress"])


def test_eval_nav_rejects_unknown_scenarios_listing_the_valid_ones(tmp_path):
    with pytest.raises(SystemExit, match=r"unknown scenario\(s\) \['ForteScenario9-v0'\]; valid scenarios: .*ForteScenario6-v0"):
        main(["eval-nav", "--methods", "dwa-plain", "--envs", "ForteScenario9-v0", "--episodes", "1",
              "--out", str(tmp_path / "x"), "--no-progress"])


class DriveStraight:
    """A method without stage timings: drives forward at 0.3 m/s."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.tile(np.array([0.3, 0.0], np.float32), (len(observation["scan"]), 1)), state


def make_drive_straight() -> DriveStraight:
    return DriveStraight()


def test_a_registered_method_runs_by_name_with_blank_timings(tmp_path, monkeypatch):
    monkeypatch.setattr(nav_methods, "_REGISTRY", nav_methods.available_methods())
    nav_methods.register_method(nav_methods.MethodSpec("straight", make_drive_straight, "drive straight"))
    with pytest.raises(ValueError, match="registered twice"):
        nav_methods.register_method(nav_methods.MethodSpec("straight", make_drive_straight))
    assert main(["eval-nav", "--methods", "straight", "--predictor", "oracle", "--envs", "ForteCorridor-v0",
                 "--episodes", "1", "--max-steps", "5", "--out", str(tmp_path / "s"), "--no-progress"]) == 0
    (row,) = read_rows(tmp_path / "s")
    assert row["method"] == "straight" and row["total_ms"] == "" and row["total_p95_ms"] == ""
    assert 0 < float(row["path_length"]) <= 5 * 0.1 * 0.3 + 1e-6  # 0.5 s at most 0.3 m/s
    config = json.loads((tmp_path / "s" / "config.json").read_text())
    assert config["resolved"]["straight"] == {"overrides": {}, "predictor": None, "config": None}


_CALLS = {"n": 0}


def make_drive_straight_then_stop() -> DriveStraight:
    """Builds a policy twice (the validation build and one episode), then is "killed"."""
    _CALLS["n"] += 1
    if _CALLS["n"] > 2:
        raise KeyboardInterrupt
    return DriveStraight()


def test_a_killed_run_keeps_its_finished_rows_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(nav_methods, "_REGISTRY", nav_methods.available_methods())
    nav_methods.register_method(nav_methods.MethodSpec("flaky", make_drive_straight_then_stop))
    argv = ["eval-nav", "--methods", "flaky", "--envs", "ForteCorridor-v0", "--episodes", "3", "--max-steps", "3",
            "--out", str(tmp_path / "k"), "--no-progress"]
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    assert [r["seed"] for r in read_rows(tmp_path / "k")] == ["0"]  # flushed before the kill
    monkeypatch.setitem(_CALLS, "n", -10)
    assert main(argv) == 0
    assert [r["seed"] for r in read_rows(tmp_path / "k")] == ["0", "1", "2"]


def test_entry_point_tables_give_methods_and_reject_unknown_keys():
    (m,) = nav_methods._from_table({"scope": {"make": make_drive_straight, "local_planner": "DWA"}}, "test")
    assert m.name == "scope" and m.local_planner == "DWA" and m.options("oracle", {"a": 1}) == {}
    with pytest.raises(ValueError, match="unknown keys \\['planner'\\]"):
        nav_methods._from_table({"scope": {"make": make_drive_straight, "planner": "DWA"}}, "test")


def test_policy_methods_take_the_predictor_and_overrides():
    reg = nav_methods.available_methods()
    assert reg["forte-dwa"].options("oracle", {"n_samples": 2}) == {"n_samples": 2, "predictor": "oracle"}
    assert reg["dwa-plain"].options("oracle", {}) == {}
    assert reg["forte-teb"].local_planner == "TEB-like"


def test_protocol_seeds_are_a_fixed_prefix():
    assert PROTOCOL_SEEDS["ForteScenario1-v0"] == tuple(range(50))
    assert protocol_seeds("ForteScenario3-v0", 20) == list(range(20))
    with pytest.raises(SystemExit, match="1..50"):
        protocol_seeds("ForteScenario3-v0", 51)
    # held-out episodes: positions 40-49
    assert protocol_seeds("ForteScenario3-v0", 10, first=40) == list(range(40, 50))
    with pytest.raises(SystemExit, match="1..10"):
        protocol_seeds("ForteScenario3-v0", 11, first=40)
    with pytest.raises(SystemExit, match="first-episode"):
        protocol_seeds("ForteScenario3-v0", 1, first=50)


def test_table_caption_names_the_seed_range():
    from forte_gym.commands.nav.report import seeds_caption

    assert seeds_caption({"a": range(40, 50), "b": range(40, 50)}) == "seeds 40-49 of each scenario's protocol list"
    assert seeds_caption({"a": range(20)}).startswith("the first N seeds")
    assert seeds_caption({"a": [40, 42]}).startswith("the first N seeds")  # not one contiguous range
    assert seeds_caption(None).startswith("the first N seeds")


def test_config_differences_name_the_changed_keys():
    old = {"env_kwargs": {"n_pedestrians": 4}, "max_steps": None, "personal_space_radius": 0.5,
           "resolved": {"a": {"config": {"tsr": {"d_g": 2.5}}}}, "seeds": {"S1": [0, 1, 2]}}
    new = {"env_kwargs": {}, "max_steps": None, "personal_space_radius": 0.5,
           "resolved": {"a": {"config": {"tsr": {"d_g": 2.0}}}, "b": {}}, "seeds": {"S1": [0, 1]}}
    assert config_differences(old, new) == [
        "env_kwargs.n_pedestrians: 4 in the run folder, '<absent>' now",
        "resolved.a.config.tsr.d_g: 2.5 in the run folder, 2.0 now"]
    # a field added later agrees only at the value the older folder was run with
    old["resolved"]["a"]["config"]["tsr"]["d_g"] = 2.0
    for value, diffs in ((1, 0), (5, 1)):
        new["resolved"]["a"]["config"]["forecast_every"] = value
        assert len([d for d in config_differences(old, new) if "forecast_every" in d]) == diffs


def test_eta_weights_each_method_by_its_own_episode_time():
    times = {"ldm": [10.0, 10.0], "dwa": [1.0]}
    assert remaining_seconds(times, {"ldm": 2, "dwa": 4, "new": 1}, parallelism=2) == pytest.approx(
        (2 * 10.0 + 4 * 1.0 + 1 * 7.0) / 2)  # "new" has no episode yet: the mean over all, 7 s
    assert remaining_seconds({}, {"ldm": 3}, 1) is None


def test_pedestrian_distances_agree_with_the_env():
    from policies import get_method

    task = EpisodeTask(get_method("dwa-plain"), {}, "ForteScenario6-v0", 0, max_steps=30)
    env = make_env(task)
    ro = rollout(env, task.method.make(), task.seed)
    d = pedestrian_distances(ro.xy[1:], ro.humans, env.unwrapped.robot_spec.radius)
    assert d.min() == pytest.approx(ro.min_dist)


def test_bench_planning_prints_every_planner(capsys):
    assert main(["bench", "planning", "--cycles", "100", "--warmup", "1"]) == 0
    text = capsys.readouterr().out
    for label in ("TSR (with hysteresis)", "TSR (no previous path)", "A* reference (w/o TSR)",
                  "DWA (module defaults)", "TEB-like", "TSR (FORTE_TSR)", "DWA (FORTE_DWA + local map)"):
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(label))
        assert "median" in line and "p90" in line and "(n=100)" in line
    assert "load average" in text and "TEB function evaluations" in text


def test_paired_ttg_compares_only_episodes_both_methods_finished():
    from forte_gym.commands.nav.report import markdown_table, paired_ttg, summarize

    def row(m, e, seed, ttg):
        return {"method": m, "env": e, "seed": str(seed), "success": str(int(ttg is not None)),
                "time_to_goal": "" if ttg is None else str(ttg), "outcome": "success" if ttg else "timeout"}

    rows = [row("dwa-plain", "A", 0, 10.0), row("forte-dwa", "A", 0, 12.0),   # shared: 12 vs 10
            row("dwa-plain", "A", 1, None), row("forte-dwa", "A", 1, 30.0),   # only FORTE: not paired
            row("dwa-plain", "B", 0, 20.0), row("forte-dwa", "B", 0, 18.0),   # shared: 18 vs 20
            row("dwa-plain", "B", 1, 5.0), row("forte-dwa", "B", 1, None)]    # only DWA: not paired
    p = paired_ttg(rows, "forte-dwa", "dwa-plain", ["A", "B"])
    assert p["envs"]["A"] == {"n": 1, "ttg": 12.0, "ttg_reference": 10.0, "ratio": pytest.approx(1.2)}
    assert p["envs"]["B"]["ratio"] == pytest.approx(0.9)
    assert p["pooled"] == {"n": 2, "ttg": 15.0, "ttg_reference": 15.0, "ratio": pytest.approx(1.0)}
    assert paired_ttg(rows, "forte-dwa", "dwa-plain", ["C"])["pooled"]["ratio"] is None
    rows = [dict(r, min_dist_pedestrian="1", min_dist_static="1") for r in rows]
    summary = summarize(rows, ["dwa-plain", "forte-dwa"], ["A", "B"])
    assert set(summary["paired_ttg"]) == {"forte-dwa"}
    assert "12.0 vs 10.0 (+20 %, n=1)" in markdown_table(summary, ["dwa-plain", "forte-dwa"], ["A", "B"])
    assert "paired_ttg" not in summarize(rows, ["forte-dwa"], ["A", "B"])


def test_nav_report_table_combines_rows_of_folders_on_the_same_episodes(small_run, tmp_path):
    from forte_gym.commands.nav_report import combined_table, parse_row

    table = combined_table([parse_row(f"plain={small_run}:dwa-plain"), parse_row(f"FORTE, x={small_run}:forte-dwa")])
    assert "| DWA | plain |" in table and "| DWA | FORTE, x |" in table
    assert "Episodes per cell: [2]" in table
    # a folder holding fewer episodes is refused, naming what it lacks
    short = tmp_path / "short"
    short.mkdir()
    lines = (small_run / "episodes.csv").read_text().splitlines()
    (short / "episodes.csv").write_text("\n".join(lines[:1] + [ln for ln in lines[1:] if ",1," not in ln]) + "\n")
    with pytest.raises(SystemExit, match="lacks"):
        combined_table([parse_row(f"a={small_run}:dwa-plain"), parse_row(f"b={short}:dwa-plain")])
    with pytest.raises(SystemExit, match="LABEL=FOLDER:METHOD"):
        parse_row("no-equals-sign")
