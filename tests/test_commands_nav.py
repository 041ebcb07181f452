"""End-to-end runs of the commands behind the README's navigation and planning tables."""
from __future__ import annotations

import csv
import json

import pytest

from forte_gym.cli import main
from forte_gym.commands.eval_nav import CSV_FIELDS


def test_eval_nav_writes_its_run_folder(tmp_path):
    out = tmp_path / "run"
    rc = main(["eval-nav", "--methods", "dwa-plain,forte-dwa", "--predictor", "copy-last", "--envs",
               "ForteCorridor-v0,ForteScenario6-v0", "--seeds", "2", "--max-steps", "15", "--workers", "1",
               "--torch-threads", "1", "--out", str(out), "--no-progress"])
    assert rc == 0
    assert {p.name for p in out.iterdir()} >= {"config.json", "episodes.csv", "summary.json", "table.md"}
    with open(out / "episodes.csv") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        assert reader.fieldnames == CSV_FIELDS
    assert len(rows) == 2 * 2 * 2
    assert {(r["method"], r["env"], r["seed"]) for r in rows} == {
        (m, e, s) for m in ("dwa-plain", "forte-dwa") for e in ("ForteCorridor-v0", "ForteScenario6-v0")
        for s in ("0", "1")}
    for r in rows:  # 15 steps cannot reach either goal: capped episodes end as timeouts
        assert r["outcome"] == "timeout" and r["success"] == "0" and int(r["steps"]) == 15
        assert float(r["total_ms"]) > 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"dwa-plain", "forte-dwa"}
    assert summary["methods"]["forte-dwa"]["mean_sr"] == 0.0
    table = (out / "table.md").read_text()
    assert "| forte-dwa |" in table and "| dwa-plain |" in table and "S6 SR %" in table
    config = json.loads((out / "config.json").read_text())
    assert config["seeds"] == [0, 1] and config["predictor"] == "copy-last"


def test_eval_nav_rejects_unknown_methods(tmp_path):
    with pytest.raises((KeyError, SystemExit, ValueError)):
        main(["eval-nav", "--methods", "forte-nope", "--envs", "ForteCorridor-v0", "--seeds", "1",
              "--out", str(tmp_path / "x"), "--no-progress"])


def test_bench_planning_prints_every_planner(capsys):
    assert main(["bench-planning", "--cycles", "100", "--warmup", "1"]) == 0
    text = capsys.readouterr().out
    for label in ("TSR (with hysteresis)", "TSR (no previous path)", "A* reference (w/o TSR)",
                  "DWA (module defaults)", "TEB-like", "TSR (FORTE_TSR)", "DWA (FORTE_DWA + local map)"):
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(label))
        assert "median" in line and "p90" in line and "(n=100)" in line
    assert "load average" in text and "TEB function evaluations" in text
