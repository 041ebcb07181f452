"""The command line: twelve subcommands, the earlier names answered with their new form, and the
wiring of the merged commands (predict-bench's two modes, nav-report --update, the baselines' hooks)."""
from __future__ import annotations

import pytest

from forte_gym.cli import COMMANDS, RENAMED, main

SUBCOMMANDS = ["demo", "render-scenarios", "collect", "train-ldm", "train-scope", "import-scope", "train-height",
               "predict-bench", "eval-nav", "nav-report", "trace-failures", "bench"]


def test_twelve_subcommands_each_listed_in_help(capsys):
    assert sorted(COMMANDS) == sorted(SUBCOMMANDS) and len(COMMANDS) <= 12
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in SUBCOMMANDS)
    assert not any(f"    {old} " in out for old in RENAMED)


@pytest.mark.parametrize("old", sorted(RENAMED))
def test_an_earlier_name_is_no_subcommand_and_says_the_new_one(old, capsys):
    with pytest.raises(SystemExit) as exc:
        main([old, "--help"])
    assert exc.value.code == 2
    assert f"{old} is now `{RENAMED[old]}`" in capsys.readouterr().err


def test_a_removed_subcommand_is_unknown(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit-residual-gain"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_bench_takes_every_target(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    out = capsys.readouterr().out
    assert all(t in out for t in ("env", "mapping", "planning", "ldm", "step", "soak"))
    with pytest.raises(SystemExit) as exc:
        main(["bench"])
    assert exc.value.code == 2


def test_predict_bench_refuses_the_options_of_the_other_mode():
    with pytest.raises(SystemExit, match="--envs.*closed-loop mode"):
        main(["predict-bench", "--data", "somewhere", "--envs", "ForteScenario1-v0"])
    with pytest.raises(SystemExit, match="--data, --split.*dataset mode"):
        main(["predict-bench", "--closed-loop", "--data", "somewhere", "--split", "val"])
    with pytest.raises(SystemExit, match="give --data DIR"):
        main(["predict-bench"])


def test_predict_bench_fills_in_each_modes_defaults():
    import argparse

    from forte_gym.commands.predict_bench import add_arguments, resolve_mode

    p = argparse.ArgumentParser()
    add_arguments(p)
    d = resolve_mode(p.parse_args(["--data", "x"]))
    assert (d.methods, d.threads, d.split, d.threshold) == ("copy-last,oracle", 0, "test", 0.5)
    assert not hasattr(d, "envs")
    c = resolve_mode(p.parse_args(["--closed-loop", "--methods", "oracle"]))
    assert (c.methods, c.threads, c.episodes, c.grid, c.calibration) == ("oracle", 2, 2, "forward", "{}")
    assert not hasattr(c, "data")


def test_nav_report_update_calls_the_blocks_and_check_exits_1_when_stale(monkeypatch, tmp_path, capsys):
    calls = []

    def fake_update(path, check=False):
        calls.append((str(path), check))
        return ["docs/results/tables/t.json"] if "stale" in str(path) else []

    monkeypatch.setattr("forte_gym.commands.nav.blocks.update_markdown", fake_update)
    assert main(["nav-report", "--update", "fresh.md", "--check"]) == 0
    assert main(["nav-report", "--update", "stale.md", "--check"]) == 1
    assert main(["nav-report", "--update", "stale.md"]) == 0
    assert calls == [("fresh.md", True), ("stale.md", True), ("stale.md", False)]
    out = capsys.readouterr().out
    assert "fresh.md: up to date" in out and "1 table(s) would change: docs/results/tables/t.json" in out
    with pytest.raises(SystemExit, match="--check goes with --update"):
        main(["nav-report", "--check"])
    with pytest.raises(SystemExit, match="leave out --row"):
        main(["nav-report", "--update", "a.md", "--row", "a=b:c"])
    with pytest.raises(SystemExit, match="give rows"):
        main(["nav-report"])


def test_the_baselines_reach_the_cli_through_their_hooks(capsys):
    from forte_gym.commands.hooks import available_hooks, hook

    names = set(available_hooks())
    assert {"scope.methods", "scope.train", "scope.import_reference", "height.train"} <= names
    assert "scope" in hook("scope.methods")
    with pytest.raises(SystemExit, match="no installed package contributes"):
        hook("no.such.hook")
    # the baselines' options come through them: the methods, the recipes, the training defaults
    for argv, want in ((["train-scope", "--help"], ("so-scope", "reference", "--teacher")),
                       (["import-scope", "--help"], ("scope++", "checkpoint")),
                       (["train-height", "--help"], ("recurrent", "--init-from"))):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        out = capsys.readouterr().out
        assert exc.value.code == 0 and all(w in out for w in want), argv


def test_the_readme_command_table_lists_every_subcommand():
    """The README's command table has one row per subcommand, no more, no less."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Commands", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"^\| `forte-gym ([a-z-]+)", section, flags=re.M)
    assert sorted(listed) == sorted(COMMANDS), listed
