"""``forte-gym nav-table``: one Table I from rows of several eval-nav run folders.

A method's rows depend on its configuration, and one run folder holds one configuration per
method name (``forte-dwa`` with the oracle forecast and ``forte-dwa`` with the LDM are two
folders). This command puts chosen (folder, method) rows side by side in the layout of
``table.md`` (Table I: SR % [Wilson 95 %] and TTG s per scenario; then the safety and compute
and compute tables, and each row's TTG paired with the ``dwa-plain`` row's when there is one),
each under its own label, after checking that every row holds exactly the same
(scenario, seed) episodes; a row that differs is refused with the episodes it lacks or adds.

Example (the README's Table I)::

    forte-gym nav-table --out docs/results/table_I.md \\
        --row "FORTE (DWA), LDM=runs/eval_nav/ldm20_fix:forte-dwa" \\
        --row "SCOPE=runs/eval_nav/table20:scope-rt" --row "plain DWA=runs/eval_nav/table20:dwa-plain"
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--row", action="append", required=True, metavar="LABEL=FOLDER:METHOD",
                   help="a table row: LABEL (its name in the table) = run folder : method name in it (repeatable)")
    p.add_argument("--out", default=None, help="write the Markdown here (default: print it)")


def parse_row(spec: str) -> tuple[str, Path, str]:
    """``"LABEL=FOLDER:METHOD"`` -> (label, folder, method)."""
    label, sep, rest = spec.partition("=")
    folder, sep2, method = rest.rpartition(":")
    if not (sep and sep2 and label.strip() and folder and method):
        raise SystemExit(f"--row {spec!r} is not LABEL=FOLDER:METHOD (e.g. 'SCOPE=runs/eval_nav/table20:scope-rt')")
    return label.strip(), Path(folder), method


def read_method_rows(folder: Path, method: str) -> list[dict[str, str]]:
    """The episode rows of ``method`` in ``folder``'s episodes.csv (read only; a partial last
    line of a run still writing is skipped)."""
    path = folder / "episodes.csv"
    if not path.exists():
        raise SystemExit(f"{path} does not exist")
    from forte_gym.commands.nav.episode import CSV_FIELDS

    with path.open(newline="") as fh:  # a cut-off row lacks its last column
        rows = [r for r in csv.DictReader(fh) if r.get("method") == method and r.get(CSV_FIELDS[-1]) is not None]
    if not rows:
        raise SystemExit(f"{path} has no rows of method {method!r}")
    return rows


def combined_table(entries: list[tuple[str, Path, str]]) -> str:
    """The Markdown of ``entries`` (label, folder, method) on their common episodes (module docstring)."""
    from forte_gym.commands.nav.report import TTG_REFERENCE, markdown_table, summarize
    from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS
    from policies.registry import available_methods

    registry = available_methods()
    labelled: list[dict[str, Any]] = []
    episodes: dict[str, set[tuple[str, int]]] = {}
    for label, folder, method in entries:
        if label in episodes:
            raise SystemExit(f"row label {label!r} is used twice")
        rows = read_method_rows(folder, method)
        episodes[label] = {(r["env"], int(r["seed"])) for r in rows}
        labelled += [dict(r, method=label) for r in rows]
    first, ref = next(iter(episodes.items()))
    for label, eps in episodes.items():
        if eps != ref:
            raise SystemExit(f"row {label!r} holds other episodes than {first!r}: lacks {sorted(ref - eps)[:6]}, "
                             f"adds {sorted(eps - ref)[:6]} (run the missing ones into its folder first)")
    order = {e: i for i, e in enumerate(ENV_IDS + PROBE_ENV_IDS)}  # registration order
    envs = sorted({e for e, _ in ref}, key=lambda e: (order.get(e, len(order)), e))
    labels = [label for label, _, _ in entries]
    reference = next((label for label, _, m in entries if m == TTG_REFERENCE), None)
    summary = summarize(labelled, labels, envs, ttg_reference=reference)
    seeds = {e: sorted(s for ee, s in ref if ee == e) for e in envs}
    planners = {label: registry[m].local_planner for label, _, m in entries if m in registry}
    descriptions = {label: f"`{m}` from `{folder}`" + (f": {registry[m].description}" if m in registry else "")
                    for label, folder, m in entries}
    return markdown_table(summary, labels, envs, planners=planners, descriptions=descriptions, seeds=seeds)


def run(args: argparse.Namespace) -> int:
    table = combined_table([parse_row(s) for s in args.row])
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(table)
        (out.with_suffix(".json")).write_text(json.dumps({"rows": args.row}, indent=2))
        print(f"wrote {out}")
    else:
        print(table)
    return 0
