"""Success rate of eval-nav run folders on the first and the second half of their protocol seeds.

    python docs/results/chance/seed_halves.py docs/results/chance/inv20_occ_a25 docs/results/ldm_vs_cvtrack/inv20_cv

For each folder (and each method in it) prints the episodes solved on each scenario's first N/2
protocol seeds (the order eval-nav ran them, which is the protocol's) and on the rest, so a
configuration tuned on the first half can be read on the second.
"""
from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path


def halves(rows: list[dict]) -> tuple[int, int, int, int]:
    by_env: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_env[r["env"]].append(r)
    a = na = b = nb = 0
    for rs in by_env.values():
        half = len(rs) // 2
        for i, r in enumerate(rs):
            ok = r["success"] in ("1", "True", "true", "1.0")
            if i < half:
                a, na = a + ok, na + 1
            else:
                b, nb = b + ok, nb + 1
    return a, na, b, nb


def main(folders: list[str]) -> None:
    for folder in folders:
        rows = list(csv.DictReader(open(Path(folder) / "episodes.csv")))
        for method in sorted({r["method"] for r in rows}):
            a, na, b, nb = halves([r for r in rows if r["method"] == method])
            print(f"{folder} {method}: first half {a}/{na} ({100 * a / max(na, 1):.1f} %), "
                  f"second half {b}/{nb} ({100 * b / max(nb, 1):.1f} %)")


if __name__ == "__main__":
    main(sys.argv[1:])
