"""Training logs: append-only CSV rows and the wall-clock progress bar of a stage."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any


class CSVLog:
    """Append-only CSV log with a fixed header (resuming appends to the same file)."""

    def __init__(self, path: Path, fields: list[str]) -> None:
        self.path, self.fields = path, fields
        new = not path.is_file()
        self._f = path.open("a", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=fields, extrasaction="ignore")
        if new:
            self._w.writeheader()

    def write(self, row: dict[str, Any]) -> None:
        self._w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def progress_bar(total: float, desc: str, enabled: bool):
    """tqdm bar over a stage's wall-clock budget ``total`` in s (disabled: a no-op bar)."""
    from tqdm import tqdm

    return tqdm(total=round(total), desc=desc, unit="s", disable=not enabled, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt}s [{elapsed}<{remaining}{postfix}]")

