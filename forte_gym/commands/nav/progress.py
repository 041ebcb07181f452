"""The progress bar of ``eval-nav``, with an ETA that knows some methods are slower.

tqdm's own estimate assumes every episode costs the same, but an LDM method's episode costs
tens of seconds and plain DWA's one; the ETA here sums, per method, its running mean episode
wall time times its episodes still to run, divided by the number of parallel workers. Rows
of earlier runs in the folder seed the means.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["remaining_seconds", "Progress"]


def remaining_seconds(episode_times: Mapping[str, Sequence[float]], remaining: Mapping[str, int],
                      parallelism: int) -> float | None:
    """Estimated wall time (s) left: sum over methods of mean episode time (s) x episodes left,
    over ``parallelism`` workers. A method without a finished episode yet is given the mean
    over every finished episode; None while no episode has finished."""
    every = [t for ts in episode_times.values() for t in ts]
    if not every:
        return None
    fallback = float(np.mean(every))
    total = sum(n * (float(np.mean(episode_times[m])) if episode_times.get(m) else fallback)
                for m, n in remaining.items())
    return total / max(1, parallelism)


class Progress:
    """A tqdm bar over ``tasks`` (objects with ``.method.name``) whose postfix holds the ETA
    and the last finished episode; ``prior_rows`` (CSV rows with ``wall_s``) seed the means."""

    def __init__(self, tasks: Iterable[Any], prior_rows: Iterable[Mapping[str, Any]], parallelism: int,
                 disable: bool = False) -> None:
        from tqdm import tqdm

        tasks = list(tasks)
        self.remaining: dict[str, int] = {}
        for t in tasks:
            self.remaining[t.method.name] = self.remaining.get(t.method.name, 0) + 1
        self.times: dict[str, list[float]] = {}
        for r in prior_rows:
            self.times.setdefault(str(r["method"]), []).append(float(r["wall_s"]))
        self.parallelism = parallelism
        self._fmt = tqdm.format_interval
        self.bar = tqdm(total=len(tasks), desc="eval-nav", disable=disable,
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self._show("")

    def eta(self) -> float | None:
        """Seconds left (see :func:`remaining_seconds`)."""
        return remaining_seconds(self.times, self.remaining, self.parallelism)

    def _show(self, last: str) -> None:
        eta = self.eta()
        self.bar.set_postfix_str(f"eta {'?' if eta is None else self._fmt(eta)}{' | ' + last if last else ''}")

    def update(self, row: Mapping[str, Any]) -> None:
        """Count one finished episode (its CSV row)."""
        m = str(row["method"])
        self.times.setdefault(m, []).append(float(row["wall_s"]))
        self.remaining[m] -= 1
        self.bar.update(1)
        self._show(f"{m} {row['env']} s{row['seed']}: {row['outcome']}")

    def close(self) -> None:
        self.bar.close()
