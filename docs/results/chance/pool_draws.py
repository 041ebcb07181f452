"""Pool several draws of the same method on the same episodes (eval-nav run folders).

    python docs/results/chance/pool_draws.py \
        "default=docs/results/chance/inv20_occ_a25;docs/results/chance/inv10_seed1+docs/results/chance/inv10b_seed1" \
        "cv-track=docs/results/ldm_vs_cvtrack/inv20_cv;docs/results/ldm_vs_cvtrack/inv20_cv_tsr1"

Each argument is LABEL=DRAW;DRAW;... and each draw is one run folder or several joined with "+"
(e.g. the two halves of the protocol seeds run apart). Every draw must hold the same episodes
(env, seed). Prints, per label: each draw's success rate, successes per scenario summed over the
draws, the pooled mean, and how many episodes end differently in at least two draws.
"""
from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path


def load_draw(spec: str) -> dict[tuple[str, str], bool]:
    out: dict[tuple[str, str], bool] = {}
    for folder in spec.split("+"):
        for r in csv.DictReader(open(Path(folder) / "episodes.csv")):
            out[(r["env"], r["seed"])] = r["success"] in ("1", "True", "true", "1.0")
    return out


def main(groups: list[str]) -> None:
    for group in groups:
        label, _, specs = group.partition("=")
        draws = [load_draw(s) for s in specs.split(";") if s]
        keys = sorted(draws[0])
        if any(sorted(d) != keys for d in draws[1:]):
            raise SystemExit(f"{label}: the draws do not hold the same episodes")
        per_env: dict[str, int] = defaultdict(int)
        n_env: dict[str, int] = defaultdict(int)
        for d in draws:
            for k in keys:
                per_env[k[0]] += d[k]
                n_env[k[0]] += 1
        rates = " / ".join(f"{100 * sum(d.values()) / len(keys):.1f}" for d in draws)
        total = sum(per_env.values())
        differ = sum(len({d[k] for d in draws}) > 1 for k in keys)
        print(f"{label}: {len(draws)} draws of {len(keys)} episodes, SR % per draw {rates}, "
              f"pooled {100 * total / (len(keys) * len(draws)):.1f} %; {differ} episodes end differently")
        print("   " + "  ".join(f"{e.replace('Forte', '').replace('-v0', '')} {per_env[e]}/{n_env[e]}"
                               for e in sorted(per_env)))


if __name__ == "__main__":
    main(sys.argv[1:])
