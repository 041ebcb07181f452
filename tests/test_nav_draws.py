"""Draws of a sampling method pooled and paired (forte_gym.commands.nav.draws), on known answers."""
from __future__ import annotations

import csv
import json

import pytest

from forte_gym.cli import main
from forte_gym.commands.eval_nav import CSV_FIELDS
from forte_gym.commands.nav.draws import (
    draw_overrides,
    load_draws,
    paired_comparison,
    parse_source,
    pooled_stats,
    sign_test_p,
)
from forte_gym.commands.nav_report import combined_table, compare, parse_row
from forte_gym.metrics.navigation import wilson_interval


def write_folder(folder, outcomes, method="forte-dwa"):
    """A run folder whose episodes.csv holds ``outcomes``: {(env, seed): success 0/1}."""
    folder.mkdir(parents=True)
    with (folder / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, restval="")
        w.writeheader()
        for (env, seed), ok in outcomes.items():
            w.writerow({"method": method, "env": env, "seed": seed, "success": int(ok),
                        "outcome": "success" if ok else "collision_pedestrian",
                        "time_to_goal": 20.0 if ok else "", "steps": 200})
    return folder


A, B = "ForteScenario1-v0", "ForteScenario2-v0"
# draw 0 and draw 1 of four episodes: (A,0) wins both, (A,1) wins one, (B,0) none, (B,1) one
DRAW0 = {(A, 0): 1, (A, 1): 1, (B, 0): 0, (B, 1): 0}
DRAW1 = {(A, 0): 1, (A, 1): 0, (B, 0): 0, (B, 1): 1}


def test_draw_overrides_shift_the_seed_and_leave_draw_zero_as_given():
    base = {"planners": {"dwa": {"chance_alpha": 0.25}}}
    assert draw_overrides(base, 0) == base
    assert draw_overrides(base, 2) == {**base, "seed": 2}
    assert draw_overrides({"seed": 3}, 2) == {"seed": 5}


def test_pooled_stats_of_two_hand_made_draws(tmp_path):
    write_folder(tmp_path / "run" / "draw0", DRAW0)
    write_folder(tmp_path / "run" / "draw1", DRAW1)
    st = pooled_stats(load_draws(str(tmp_path / "run")))
    assert st["method"] is None
    o = st["overall"]
    assert (o["episodes"], o["draws"], o["successes"]) == (4, 2, 4)
    assert o["sr"] == pytest.approx(50.0) and o["sr_per_draw"] == pytest.approx([50.0, 50.0])
    assert o["episodes_differing"] == 2  # (A,1) and (B,1)
    lo, hi = wilson_interval(2.0, 4)  # per-episode means 1, 0.5, 0, 0.5 sum to 2 of 4 episodes
    assert o["sr_ci95"] == pytest.approx([100 * lo, 100 * hi])
    assert st["envs"][A]["sr"] == pytest.approx(75.0) and st["envs"][B]["sr"] == pytest.approx(25.0)
    assert st["envs"][A]["sr_per_draw"] == pytest.approx([100.0, 50.0])
    assert st["mean_sr"] == pytest.approx(50.0) and st["mean_sr_per_draw"] == pytest.approx([50.0, 50.0])


def test_sources_join_halves_with_plus_and_list_draws_with_semicolons(tmp_path):
    write_folder(tmp_path / "h0", {k: v for k, v in DRAW0.items() if k[1] == 0})
    write_folder(tmp_path / "h1", {k: v for k, v in DRAW0.items() if k[1] == 1})
    write_folder(tmp_path / "d1", DRAW1)
    assert parse_source(f"{tmp_path}/h0+{tmp_path}/h1;{tmp_path}/d1") == [[tmp_path / "h0", tmp_path / "h1"],
                                                                          [tmp_path / "d1"]]
    st = pooled_stats(load_draws(f"{tmp_path}/h0+{tmp_path}/h1;{tmp_path}/d1"))
    assert st["overall"]["sr_per_draw"] == pytest.approx([50.0, 50.0]) and st["overall"]["episodes_differing"] == 2
    with pytest.raises(SystemExit, match="other episodes"):  # a half is not a draw of the whole
        load_draws(f"{tmp_path}/h0;{tmp_path}/d1")
    write_folder(tmp_path / "two", DRAW0, method="dwa-plain")
    with (tmp_path / "two" / "episodes.csv").open("a", newline="") as fh:
        csv.DictWriter(fh, fieldnames=CSV_FIELDS, restval="").writerow(
            {"method": "forte-dwa", "env": A, "seed": 0, "success": 1, "outcome": "success"})
    with pytest.raises(SystemExit, match="name one"):
        load_draws(str(tmp_path / "two"))


def test_sign_test_known_values():
    assert sign_test_p(0, 7) == pytest.approx(2 / 2 ** 7)
    assert sign_test_p(3, 3) == pytest.approx(1.0) and sign_test_p(0, 0) == 1.0
    assert sign_test_p(10, 1) == pytest.approx(2 * (1 + 11) / 2 ** 11)


def test_paired_comparison_counts_the_episodes_each_row_does_better(tmp_path):
    write_folder(tmp_path / "a" / "draw0", DRAW0)
    write_folder(tmp_path / "a" / "draw1", DRAW1)
    write_folder(tmp_path / "b", {(A, 0): 0, (A, 1): 0, (B, 0): 0, (B, 1): 1})
    c = paired_comparison(load_draws(str(tmp_path / "a")), load_draws(str(tmp_path / "b")))
    o = c["overall"]
    # per-episode means a: 1, .5, 0, .5 against b: 0, 0, 0, 1 -> a better on 2, b on 1, one tie
    assert (o["a_better"], o["b_better"], o["episodes"]) == (2, 1, 4)
    assert o["diff"] == pytest.approx(100 * (1 + 0.5 + 0 - 0.5) / 4)
    assert o["p_sign"] == pytest.approx(1.0)
    assert c["envs"][A]["a_better"] == 2 and c["envs"][B]["b_better"] == 1
    table, stats = compare([parse_row(f"a={tmp_path}/a"), parse_row(f"b={tmp_path}/b:forte-dwa")])
    assert "| a | 2 |" in table and "| b vs a |" in table and stats["paired_with_first"]["b"]["overall"]["a_better"] == 1
    write_folder(tmp_path / "c", {(A, 0): 1})
    with pytest.raises(SystemExit, match="other episodes"):
        paired_comparison(load_draws(str(tmp_path / "a")), load_draws(str(tmp_path / "c")))


SMALL = ["--predictor", "copy-last", "--envs", "ForteScenario6-v0", "--episodes", "1", "--max-steps", "15",
         "--torch-threads", "1", "--no-progress"]


def test_eval_nav_draws_run_draw_folders_and_pool_them(tmp_path):
    out = tmp_path / "draws"
    assert main(["eval-nav", "--methods", "forte-dwa", *SMALL, "--draws", "2", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"draw0", "draw1", "draws.json", "draws.md"}
    configs = [json.loads((out / f"draw{k}" / "config.json").read_text()) for k in range(2)]
    assert [c["invocations"][0]["overrides"] for c in configs] == [{}, {"seed": 1}]
    assert [c["resolved"]["forte-dwa"]["config"]["seed"] for c in configs] == [0, 1]
    pooled = json.loads((out / "draws.json").read_text())["methods"]["forte-dwa"]
    assert pooled["overall"]["draws"] == 2 and pooled["overall"]["episodes"] == 1
    # copy-last samples nothing: its two draws end alike
    assert pooled["overall"]["episodes_differing"] == 0
    # draw 0 is the run without --draws
    plain = tmp_path / "plain"
    assert main(["eval-nav", "--methods", "forte-dwa", *SMALL, "--out", str(plain)]) == 0
    rows = [list(csv.DictReader((f / "episodes.csv").open()))[0] for f in (out / "draw0", plain)]
    assert rows[0]["outcome"] == rows[1]["outcome"] and rows[0]["steps"] == rows[1]["steps"]
    assert rows[0]["min_dist_pedestrian"] == rows[1]["min_dist_pedestrian"]
    # nav-report reads the draws folder as one pooled row
    table = combined_table([parse_row(f"pooled={out}:forte-dwa"), parse_row(f"one={plain}:forte-dwa")])
    assert "| DWA | pooled |" in table and "2 draws pooled" in table and "Episodes per cell: [1]" in table
    with pytest.raises(SystemExit, match="take none"):
        main(["eval-nav", "--methods", "goal-seeking", *SMALL, "--draws", "2", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="one draw"):
        main(["eval-nav", "--methods", "forte-dwa", *SMALL, "--draws", "2", "--out", str(plain)])
