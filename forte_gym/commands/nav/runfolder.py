"""The run folder of ``eval-nav``: resumable storage of the per-episode results.

Files: ``config.json`` (the resolved configuration, see :mod:`.protocol`), ``episodes.csv``
(one row per finished episode, columns ``CSV_FIELDS``) and ``trajectories.jsonl`` (one JSON
line per finished episode: method, env, seed, outcome, the robot's xy in m). Both are
appended and flushed as each episode finishes, the trajectory first: ``episodes.csv`` is the
record of what is done, so a kill loses at most the episodes in flight, and a line cut off by
a kill is dropped when the folder is opened again.
"""
from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from forte_gym.commands.nav.episode import CSV_FIELDS, EpisodeResult
from forte_gym.commands.nav.protocol import config_differences, merge_config

__all__ = ["RunFolder", "next_run_dir", "row_key"]


def next_run_dir(root: Path) -> Path:
    """A new numbered folder ``root/NNN`` (one past the largest number there)."""
    root.mkdir(parents=True, exist_ok=True)
    nums = [int(p.name) for p in root.iterdir() if p.name.isdigit()]
    d = root / f"{(max(nums) + 1 if nums else 1):03d}"
    d.mkdir()
    return d


def row_key(row: dict[str, Any]) -> tuple[str, str, int]:
    """(method, env, seed) of a CSV row or trajectory record."""
    return str(row["method"]), str(row["env"]), int(row["seed"])


def _drop_partial_line(path: Path) -> None:
    """Cut a file back to its last complete line (a kill may have left half a line)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


class RunFolder:
    """One run folder (created if missing)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.config_path = self.path / "config.json"
        self.csv_path = self.path / "episodes.csv"
        self.traj_path = self.path / "trajectories.jsonl"
        for p in (self.csv_path, self.traj_path):
            if p.exists():
                _drop_partial_line(p)

    def adopt_config(self, config: dict[str, Any]) -> dict[str, Any]:
        """Write ``config`` to a new folder, or merge it into the folder's after checking that
        they agree on what the rows depend on (``SystemExit`` naming every difference)."""
        if self.config_path.exists():
            old = json.loads(self.config_path.read_text())
            diffs = config_differences(old, config)
            if diffs:
                raise SystemExit(f"{self.path} holds a run with another configuration; use another --out or "
                                 "the same options. Differences:\n  " + "\n  ".join(diffs))
            config = merge_config(old, config)
        self.config_path.write_text(json.dumps(config, indent=2))
        return config

    def rows(self) -> list[dict[str, str]]:
        """The finished episodes' rows (strings, as read back from the CSV)."""
        if not self.csv_path.exists() or self.csv_path.stat().st_size == 0:
            return []
        with self.csv_path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames != CSV_FIELDS:
                missing = [f for f in CSV_FIELDS if f not in (reader.fieldnames or [])]
                raise SystemExit(f"{self.csv_path} has other columns than this version writes (missing: {missing}); "
                                 "use another --out")
            return list(reader)

    def trajectories(self) -> dict[tuple[str, str, int], dict[str, Any]]:
        """The recorded trajectories by (method, env, seed); a repeated key keeps the last."""
        if not self.traj_path.exists():
            return {}
        with self.traj_path.open() as fh:
            records = [json.loads(line) for line in fh if line.strip()]
        return {row_key(r): r for r in records}

    @contextmanager
    def appender(self) -> Iterator[Any]:
        """A function ``append(result)`` that writes one :class:`EpisodeResult` and flushes."""
        new_csv = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        with self.csv_path.open("a", newline="") as fcsv, self.traj_path.open("a") as ftraj:
            writer = csv.DictWriter(fcsv, fieldnames=CSV_FIELDS)
            if new_csv:
                writer.writeheader()
                fcsv.flush()

            def append(result: EpisodeResult) -> None:
                ftraj.write(json.dumps(result.trajectory) + "\n")
                ftraj.flush()
                writer.writerow(result.row)
                fcsv.flush()

            yield append
