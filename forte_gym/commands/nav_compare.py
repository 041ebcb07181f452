"""``forte-gym nav-compare``: rows of eval-nav runs pooled over their draws, each paired with the first.

Each ``ROW`` is ``LABEL=SOURCE[:METHOD]``: SOURCE a run folder (one draw), an ``eval-nav
--draws`` folder (its draws), folders joined with ``+`` into one draw (the halves of a seed list
run apart) or draws listed with ``;``; METHOD may be left out when the folders hold one method.
Prints (and with ``--out`` writes as Markdown and JSON) one table of the pooled success rates
(per scenario, the mean with its interval, each draw's mean, the episodes that end differently
across draws), then every later row paired with the first on the same episodes: per scenario
and over all, the episodes where each row does better, the exact sign test on them and the
difference in points (:mod:`forte_gym.commands.nav.draws`).

Example (three draws of FORTE's default against cv-track, the invisible crowd's protocol
seeds; docs/navigation.md)::

    forte-gym nav-compare "default=runs/inv20_default" \\
        "cv-track=docs/results/ldm_vs_cvtrack/inv20_cv;docs/results/ldm_vs_cvtrack/inv20_cv_tsr1"
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("rows", nargs="+", metavar="LABEL=SOURCE[:METHOD]",
                   help="a row: its label = run folder(s) (';' between draws, '+' joins folders into one draw) : method")
    p.add_argument("--out", default=None, help="write the Markdown here and the statistics beside it as .json")


def parse_compare_row(spec: str) -> tuple[str, str, str | None]:
    """``"LABEL=SOURCE[:METHOD]"`` -> (label, source, method or None). A METHOD is told from a
    path by not containing '/'."""
    label, sep, rest = spec.partition("=")
    if not (sep and label.strip() and rest):
        raise SystemExit(f"row {spec!r} is not LABEL=SOURCE[:METHOD]")
    source, sep2, method = rest.rpartition(":")
    if not sep2 or "/" in method or not source:
        return label.strip(), rest, None
    return label.strip(), source, method


def compare(rows: list[tuple[str, str, str | None]]) -> tuple[str, dict]:
    """The Markdown and the statistics of ``rows`` (module docstring)."""
    from forte_gym.commands.nav.draws import (
        load_draws,
        markdown_comparison,
        markdown_pooled,
        paired_comparison,
        pooled_stats,
    )

    labels = [label for label, _, _ in rows]
    if len(set(labels)) != len(labels):
        raise SystemExit(f"row labels must differ: {labels}")
    draws = {label: load_draws(source, method) for label, source, method in rows}
    pooled = {label: pooled_stats(d) for label, d in draws.items()}
    first = labels[0]
    paired = {label: paired_comparison(draws[label], draws[first]) for label in labels[1:]}
    parts = [markdown_pooled(pooled)] + [markdown_comparison(label, first, paired[label]) for label in labels[1:]]
    sources = {label: source for label, source, _ in rows}
    return "\n".join(parts), {"rows": sources, "pooled": pooled, "paired_with_first": paired}


def run(args: argparse.Namespace) -> int:
    table, stats = compare([parse_compare_row(s) for s in args.rows])
    print(table)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(table)
        out.with_suffix(".json").write_text(json.dumps(stats, indent=2))
        print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0
