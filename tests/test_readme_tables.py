"""The generated tables of README.md and docs/*.md equal their regeneration from the committed run
folders, and forte_gym.commands.nav.blocks rewrites a block to the known table of a hand-made run."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from forte_gym.commands.nav.blocks import CLOSE_MARKER, find_blocks, repo_root, update_markdown
from forte_gym.commands.nav.episode import CSV_FIELDS

ROOT = Path(__file__).resolve().parents[1]
MARKER = "<!-- nav-report table:"
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").glob("*.md") if MARKER in p.read_text(encoding="utf-8"))]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_committed_tables_equal_their_regeneration(page):
    """Every block holds what `forte-gym nav-report --update PAGE` would write (run it if not)."""
    assert update_markdown(page, check=True) == [], f"stale table in {page}: run forte-gym nav-report --update {page}"


def test_readme_has_one_headline_table_per_crowd_setting():
    blocks = find_blocks(ROOT.joinpath("README.md").read_text(encoding="utf-8").splitlines(keepends=True))
    assert {"docs/results/tables/table_I_invisible.json", "docs/results/tables/table_I_paper.json"} <= {
        b.rows for b in blocks}


# ---- known answers on a hand-made repository ----------------------------------------------------

S1, S2 = "ForteScenario1-v0", "ForteScenario2-v0"


def write_run(folder: Path, episodes: dict[str, dict[tuple[str, int], float | None]],
              env_kwargs: dict | None = None) -> Path:
    """A run folder as eval-nav writes it: config.json and episodes.csv; ``episodes``: method ->
    {(env, seed): time to goal, None for a collision}."""
    folder.mkdir(parents=True)
    envs = sorted({e for eps in episodes.values() for e, _ in eps})
    seeds = {e: sorted({s for eps in episodes.values() for ee, s in eps if ee == e}) for e in envs}
    (folder / "config.json").write_text(json.dumps({"command": "eval-nav", "methods": list(episodes), "envs": envs,
                                                    "seeds": seeds, "env_kwargs": env_kwargs or {}}, indent=2))
    with (folder / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, restval="")
        w.writeheader()
        for method, eps in episodes.items():
            for (env, seed), ttg in eps.items():
                ok = ttg is not None
                w.writerow({"method": method, "env": env, "seed": seed, "success": int(ok),
                            "outcome": "success" if ok else "collision_pedestrian",
                            "time_to_goal": ttg if ok else "", "sim_time": ttg if ok else 9.0, "steps": 100})
    return folder


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """tmp_path/repo (a .git folder marks its root) with a run of two methods, two draws of
    forte-dwa and a run of other episodes; the current dir is outside it."""
    root = tmp_path / "repo"
    (root / ".git").mkdir(parents=True)
    write_run(root / "runs" / "main", {
        "dwa-plain": {(S1, 0): 20.0, (S1, 1): None, (S2, 0): None, (S2, 1): None},
        "forte-dwa": {(S1, 0): 18.0, (S1, 1): 22.0, (S2, 0): 30.0, (S2, 1): None}})
    write_run(root / "runs" / "draws" / "draw0", {"forte-dwa": {(S1, 0): 10.0, (S1, 1): 20.0, (S2, 0): None, (S2, 1): None}})
    write_run(root / "runs" / "draws" / "draw1", {"forte-dwa": {(S1, 0): 30.0, (S1, 1): None, (S2, 0): None, (S2, 1): 40.0}})
    write_run(root / "runs" / "short", {"forte-dwa": {(S1, 0): 10.0, (S1, 1): 20.0}})
    (root / "docs").mkdir()
    rows = ["plain=runs/main:dwa-plain", "**FORTE**=runs/main:forte-dwa", "pooled=runs/draws/draw0;runs/draws/draw1:forte-dwa"]
    (root / "docs" / "rows.json").write_text(json.dumps({"rows": rows}))
    monkeypatch.chdir(tmp_path)
    return root


# plain: S1 1/2, S2 0/2 -> 25.0, Wilson(1, 4) = [4.6, 69.9] %; TTG 20
# FORTE: S1 2/2, S2 1/2 -> 75.0, Wilson(3, 4) = [30.1, 95.4] %; TTG (18 + 22 + 30) / 3
# pooled: S1 3/4, S2 1/4 episode-draws -> 50.0; per-episode means 1, .5, 0, .5 -> Wilson(2, 4) = [15.0, 85.0] %;
#         TTG (10 + 20 + 30 + 40) / 4
KNOWN = """\
| Method | local planner | S1 | S2 | mean SR % [95 % CI] | TTG s |
|---|---|---:|---:|---:|---:|
| plain | DWA | 50 | 0 | 25.0 [5, 70] | 20.0 |
| **FORTE** | DWA | 100 | 50 | 75.0 [30, 95] | 23.3 |
| pooled | DWA | 75 | 25 | 50.0 [15, 85] | 25.0 |

4 episodes per row: seeds 0-1 of S1, S2, env defaults (the invisible crowd). SR % per scenario; mean over scenarios with its Wilson 95 % interval; \
TTG: mean time to goal over the successful episodes of all scenarios. pooled pools 2 draws of its sampling noise \
(SR over the episode-draws, interval on the episodes).
"""

BEFORE = "# A page\n\nText before, kept as is.\n\n"
AFTER = "\nText after | with a pipe.\n\n```markdown\n<!-- nav-report table: rows=docs/missing.json -->\n```\n"


def page(body: str, rows: str = "docs/rows.json") -> str:
    return f"{BEFORE}<!-- nav-report table: rows={rows} -->\n{body}{CLOSE_MARKER}\n{AFTER}"


def test_a_stale_block_is_rewritten_to_the_known_table_and_text_outside_is_kept(repo):
    md = repo / "docs" / "page.md"
    md.write_text(page("| stale | table |\n"))
    assert repo_root(md) == repo
    assert update_markdown(md) == ["docs/rows.json"]
    assert md.read_text() == page(KNOWN)  # the fenced marker example after the block is text
    assert update_markdown(md) == [] and update_markdown(md, check=True) == []


def test_check_reports_a_stale_block_and_leaves_the_file_unchanged(repo):
    md = repo / "docs" / "page.md"
    stale = page(KNOWN.replace("| 25.0 [5, 70] |", "| 26.0 [5, 70] |"))
    md.write_text(stale)
    assert update_markdown(str(md), check=True) == ["docs/rows.json"]
    assert md.read_text() == stale


def test_a_row_with_other_episodes_is_refused(repo):
    (repo / "docs" / "short.json").write_text(json.dumps(["a=runs/main:forte-dwa", "b=runs/short:forte-dwa"]))
    md = repo / "docs" / "page.md"
    md.write_text(page("", rows="docs/short.json"))
    with pytest.raises(SystemExit, match="row 'b' holds other episodes than 'a'"):
        update_markdown(md, check=True)


def test_an_unclosed_block_and_a_missing_rows_file_are_refused(repo):
    md = repo / "docs" / "page.md"
    md.write_text(f"{BEFORE}<!-- nav-report table: rows=docs/rows.json -->\n| old |\n")
    with pytest.raises(SystemExit, match="not closed"):
        update_markdown(md, check=True)
    md.write_text(page("", rows="docs/nothing.json"))
    with pytest.raises(SystemExit, match="does not exist"):
        update_markdown(md, check=True)


def test_a_row_without_method_reads_the_folders_only_method(repo):
    from forte_gym.commands.nav.blocks import block_table, parse_row

    assert parse_row("a=runs/draws") == ("a", "runs/draws", None)
    assert parse_row("a=runs/x;runs/y:forte-dwa") == ("a", "runs/x;runs/y", "forte-dwa")
    table = block_table(["pooled=runs/draws"], repo)  # a draws folder: its draw0, draw1
    assert "| pooled | DWA | 75 | 25 | 50.0 [15, 85] | 25.0 |" in table
    with pytest.raises(SystemExit, match="name one"):
        block_table(["both=runs/main"], repo)


def test_rows_of_two_crowd_settings_are_refused_and_the_setting_is_named(repo):
    from forte_gym.commands.nav.blocks import block_table

    paper = {"crowd_model": "pedsim", "robot_interaction": "visible"}
    write_run(repo / "runs" / "paper", {"forte-dwa": {(S1, 0): 18.0, (S1, 1): 22.0, (S2, 0): 30.0, (S2, 1): None}},
              env_kwargs=paper)
    with pytest.raises(SystemExit, match="different env settings"):
        block_table(["a=runs/main:forte-dwa", "b=runs/paper:forte-dwa"], repo)
    table = block_table(["b=runs/paper:forte-dwa"], repo)
    assert "env kwargs crowd_model='pedsim', robot_interaction='visible'. SR %" in table
