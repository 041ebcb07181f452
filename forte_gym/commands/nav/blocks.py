"""Generated tables in Markdown files: the blocks that ``forte-gym nav-report --update`` rewrites.

A block is a pair of HTML comments, each on a line of its own and outside fenced code, around
a generated table::

    <!-- nav-report table: rows=docs/results/tables/table_I_invisible.json -->
    | Method | local planner | S1 | ... | mean SR % [95 % CI] | TTG s |
    ...
    <!-- /nav-report -->

The rows file (JSON, committed next to the data) lists the table's rows, ``{"rows":
["LABEL=SOURCE:METHOD", ...]}`` (a bare list is accepted too; ``:METHOD`` may be left out when
the folders hold one method, as in ``nav-report --row``). SOURCE is what
:func:`forte_gym.commands.nav.draws.parse_source` accepts: a run folder, an ``eval-nav --draws``
folder, draws joined with ``;`` and halves of a seed list joined with ``+``. Every path (the
rows file's and the run folders') is relative to the repository root, the folder holding the
Markdown file's ``.git`` (else its ``setup.py`` / ``pyproject.toml``, else the file's own
folder); a path that does not exist there is tried relative to the current directory.

:func:`update_markdown` regenerates every block from the committed run folders and writes the
file unless ``check``; text outside the blocks is never touched. Every row of a block must hold
the same (scenario, seed) episodes, as ``nav-report``'s tables require, and every run folder of a
block the same env kwargs (the crowd setting, which the caption names); a row that differs is
refused.

The table (:func:`block_table`): per row the local planner (the method registry's), SR % per
scenario, the mean over scenarios with its Wilson 95 % interval and the mean TTG (s) over the
successful episodes of all scenarios. A row of several draws pools its SR over the
episode-draws and takes its interval from :func:`~forte_gym.commands.nav.draws.pooled_stats`
(Wilson's on the episodes, each counted by its mean success over the draws); its TTG is the
mean over every successful episode-draw.
"""
from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["OPEN_MARKER", "CLOSE_MARKER", "Block", "parse_row", "repo_root", "find_blocks", "block_table",
           "update_markdown"]

OPEN_MARKER = "<!-- nav-report table: rows={rows} -->"
CLOSE_MARKER = "<!-- /nav-report -->"
_OPEN_RE = re.compile(r"<!--\s*nav-report\s+table:\s*rows=(\S+)\s*-->")
_CLOSE_RE = re.compile(r"<!--\s*/nav-report\s*-->")
_FENCE_RE = re.compile(r"^\s*(```|~~~)")


class Block:
    """One block of a Markdown file: its rows file (as written in the marker) and the line
    range of its body, ``lines[start:end]`` (between the two marker lines)."""

    def __init__(self, rows: str, start: int, end: int) -> None:
        self.rows, self.start, self.end = rows, start, end

    def __repr__(self) -> str:
        return f"Block(rows={self.rows!r}, lines {self.start}-{self.end})"


def parse_row(spec: str) -> tuple[str, str, str | None]:
    """``"LABEL=SOURCE[:METHOD]"`` -> (label, source, method or None), as ``nav-report --row``
    reads it: a METHOD is told from a path by not containing '/'; without one the row's folders
    must hold one method."""
    label, sep, rest = spec.partition("=")
    if not (sep and label.strip() and rest.strip()):
        raise SystemExit(f"row {spec!r} is not LABEL=SOURCE:METHOD (e.g. 'SCOPE=docs/results/scope/table_I_rerun:scope-rt')")
    source, sep2, method = rest.rpartition(":")
    if not sep2 or "/" in method or not source.strip() or not method.strip():
        return label.strip(), rest.strip(), None
    return label.strip(), source.strip(), method.strip()


def repo_root(path: str | Path) -> Path:
    """The repository root of the file ``path``: the nearest folder above it holding ``.git``,
    else ``setup.py`` or ``pyproject.toml``, else the file's own folder."""
    start = Path(path).resolve().parent
    for markers in ((".git",), ("setup.py", "pyproject.toml")):
        for d in (start, *start.parents):
            if any((d / m).exists() for m in markers):
                return d
    return start


def _resolve(p: str, root: Path) -> Path:
    """``p`` absolute, else relative to ``root``, else (when only that exists) to the current dir."""
    path = Path(p)
    if path.is_absolute():
        return path
    if (root / path).exists() or not path.exists():
        return root / path
    return path.resolve()


def _resolve_source(source: str, root: Path) -> str:
    """``source`` with every folder resolved (its ``;`` and ``+`` structure kept)."""
    return ";".join("+".join(str(_resolve(p.strip(), root)) for p in spec.split("+") if p.strip())
                    for spec in source.split(";") if spec.strip())


def find_blocks(lines: Sequence[str]) -> list[Block]:
    """The blocks of a Markdown file's ``lines`` (markers inside fenced code are text)."""
    blocks: list[Block] = []
    fence, i = False, 0
    while i < len(lines):
        line = lines[i]
        if _FENCE_RE.match(line):
            fence = not fence
        elif not fence and (m := _OPEN_RE.fullmatch(line.strip())):
            for j in range(i + 1, len(lines)):
                if _CLOSE_RE.fullmatch(lines[j].strip()):
                    break
                if _OPEN_RE.fullmatch(lines[j].strip()) or _FENCE_RE.match(lines[j]):
                    raise SystemExit(f"line {i + 1}: the nav-report block of {m.group(1)} is not closed by "
                                     f"{CLOSE_MARKER!r} before line {j + 1}")
            else:
                raise SystemExit(f"line {i + 1}: the nav-report block of {m.group(1)} is not closed by {CLOSE_MARKER!r}")
            blocks.append(Block(m.group(1), i + 1, j))
            i = j
        elif not fence and _CLOSE_RE.fullmatch(line.strip()):
            raise SystemExit(f"line {i + 1}: {CLOSE_MARKER!r} without an opening nav-report marker")
        i += 1
    return blocks


def _read_rows(rows_file: Path) -> list[str]:
    if not rows_file.exists():
        raise SystemExit(f"rows file {rows_file} does not exist")
    data = json.loads(rows_file.read_text())
    rows = data.get("rows") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not rows or not all(isinstance(r, str) for r in rows):
        raise SystemExit(f"{rows_file}: expected {{\"rows\": [\"LABEL=SOURCE:METHOD\", ...]}} with at least one row")
    return rows


def _seed_caption(episodes: set[tuple[str, int]], envs: Sequence[str]) -> str:
    from forte_gym.commands.nav.report import short_env

    seeds = {tuple(sorted(s for e, s in episodes if e == env)) for env in envs}
    names = [short_env(e) for e in envs]
    nums = [int(n[1:]) if n[:1] == "S" and n[1:].isdigit() else None for n in names]
    if len(names) > 2 and None not in nums and nums == list(range(nums[0], nums[0] + len(nums))):
        scen = f"{names[0]}-{names[-1]}"
    else:
        scen = ", ".join(names)
    if len(seeds) == 1:
        (s,) = seeds
        if list(s) == list(range(s[0], s[0] + len(s))):
            return f"{len(episodes)} episodes per row: seeds {s[0]}-{s[-1]} of {scen}"
    return f"{len(episodes)} episodes per row ({scen})"


def _one_setting(entries: Sequence[tuple[str, str]], root: Path) -> str:
    """The env kwargs (the crowd setting) that every run folder of ``entries`` (label, source) was
    run with, as the caption names them; ``SystemExit`` when two folders differ."""
    from forte_gym.commands.nav.draws import parse_source

    seen: dict[str, tuple[str, Path]] = {}
    for label, source in entries:
        for folders in parse_source(_resolve_source(source, root)):
            for f in folders:
                kw = json.loads((Path(f) / "config.json").read_text()).get("env_kwargs") or {}
                seen.setdefault(json.dumps(kw, sort_keys=True), (label, Path(f)))
    if len(seen) > 1:
        raise SystemExit("the rows of one table ran in different env settings: " + "; ".join(
            f"{label!r} ({folder}) with env kwargs {kw}" for kw, (label, folder) in seen.items()))
    kw = json.loads(next(iter(seen)))
    return "env defaults (the invisible crowd)" if not kw else "env kwargs " + ", ".join(
        f"{k}={v!r}" for k, v in sorted(kw.items()))


def block_table(rows: Sequence[str], root: str | Path = ".") -> str:
    """The Markdown of one block (module docstring) from ``rows`` (``"LABEL=SOURCE:METHOD"``,
    paths relative to ``root``), ending with a newline."""
    from forte_gym.commands.nav.draws import load_draws, pooled_stats
    from forte_gym.commands.nav.report import episode_stats, short_env
    from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS
    from policies.registry import available_methods

    registry: dict[str, Any] = dict(available_methods())
    root = Path(root)
    entries = [parse_row(r) for r in rows]
    loaded = []
    for label, source, method in entries:
        if any(label == other for other, *_ in loaded):
            raise SystemExit(f"row label {label!r} is used twice")
        draws = load_draws(_resolve_source(source, root), method)
        loaded.append((label, method, draws))
    setting = _one_setting([(label, source) for label, source, _ in entries], root)
    first, _, ref_draws = loaded[0]
    ref = set(ref_draws.episodes)
    for label, _, draws in loaded[1:]:
        eps = set(draws.episodes)
        if eps != ref:
            raise SystemExit(f"row {label!r} holds other episodes than {first!r}: lacks {sorted(ref - eps)[:6]}, "
                             f"adds {sorted(eps - ref)[:6]} (run the missing ones into its folder first)")
    order = {e: i for i, e in enumerate((*ENV_IDS, *PROBE_ENV_IDS))}
    envs = sorted({e for e, _ in ref}, key=lambda e: (order.get(e, len(order)), e))
    lines = ["| Method | local planner | " + " | ".join(short_env(e) for e in envs) + " | mean SR % [95 % CI] | TTG s |",
             "|---|---|" + "---:|" * len(envs) + "---:|---:|"]
    pooled_labels = []
    for label, method, draws in loaded:
        st = pooled_stats(draws)
        ttg = episode_stats([r for d in draws.rows for r in d.values()])["ttg_mean"]
        lo, hi = st["overall"]["sr_ci95"]
        spec = registry.get(method or next(iter(draws.rows[0].values()))["method"])
        planner = getattr(spec, "local_planner", None) or "--"
        cells = [f"{st['envs'][e]['sr']:.0f}" for e in envs]
        lines.append(f"| {label} | {planner} | " + " | ".join(cells) + f" | {st['mean_sr']:.1f} [{lo:.0f}, {hi:.0f}] | "
                     + ("-" if ttg is None else f"{ttg:.1f}") + " |")
        if len(draws.rows) > 1:
            pooled_labels.append(f"{label.replace('**', '')} pools {len(draws.rows)} draws")
    caption = (f"{_seed_caption(ref, envs)}, {setting}. SR % per scenario; mean over scenarios with its Wilson 95 % interval; "
               "TTG: mean time to goal over the successful episodes of all scenarios.")
    if pooled_labels:
        caption += (" " + "; ".join(pooled_labels) + " of its sampling noise (SR over the episode-draws, "
                    "interval on the episodes).")
    return "\n".join(lines) + "\n\n" + caption + "\n"


def update_markdown(path: str | Path, check: bool = False) -> list[str]:
    """Regenerate every block of the Markdown file ``path`` from its rows files and run folders
    (module docstring); write the file unless ``check`` (or nothing changed). Returns the rows
    files (as the markers name them) of the blocks whose content changed."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    root = repo_root(path)
    changed: list[str] = []
    out: list[str] = []
    pos = 0
    for block in find_blocks(lines):
        body = block_table(_read_rows(_resolve(block.rows, root)), root)
        old = "".join(lines[block.start:block.end])
        out += lines[pos:block.start]
        out.append(body)
        pos = block.end
        if old != body:
            changed.append(block.rows)
    out += lines[pos:]
    if changed and not check:
        path.write_text("".join(out), encoding="utf-8")
    return changed
