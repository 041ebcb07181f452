"""``forte-gym nav-table``: one Table I from rows of several eval-nav run folders.

A method's rows depend on its configuration, and one run folder holds one configuration per
method name (``forte-dwa`` with the oracle forecast and ``forte-dwa`` with the LDM are two
folders). This command puts chosen (folder, method) rows side by side in the layout of
``table.md`` (Table I: SR % [Wilson 95 %] and TTG s per scenario; then the safety and compute
and compute tables, and each row's TTG paired with the ``dwa-plain`` row's when there is one),
each under its own label, after checking that every row holds exactly the same
(scenario, seed) episodes; a row that differs is refused with the episodes it lacks or adds.
A row may be several draws of a sampling method (an ``eval-nav --draws`` folder, or run
folders joined with ``;``, halves of a seed list with ``+``): its SR pools the episode-draws
and its interval is Wilson's on the episodes (:mod:`forte_gym.commands.nav.draws`).

Example (the README's Table I)::

    forte-gym nav-table --out docs/results/table_I.md \\
        --row "FORTE (DWA), LDM=runs/eval_nav/ldm20_fix:forte-dwa" \\
        --row "SCOPE=runs/eval_nav/table20:scope-rt" --row "plain DWA=runs/eval_nav/table20:dwa-plain"
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from forte_gym.commands.nav.draws import Draws


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--row", action="append", required=True, metavar="LABEL=FOLDER:METHOD",
                   help="a table row: LABEL (its name in the table) = run folder : method name in it (repeatable)")
    p.add_argument("--out", default=None, help="write the Markdown here (default: print it)")


def parse_row(spec: str) -> tuple[str, str, str]:
    """``"LABEL=SOURCE:METHOD"`` -> (label, source, method); SOURCE is a run folder, a draws
    folder or draws joined with ``+`` and ``;`` (:func:`forte_gym.commands.nav.draws.parse_source`)."""
    label, sep, rest = spec.partition("=")
    source, sep2, method = rest.rpartition(":")
    if not (sep and sep2 and label.strip() and source and method):
        raise SystemExit(f"--row {spec!r} is not LABEL=FOLDER:METHOD (e.g. 'SCOPE=runs/eval_nav/table20:scope-rt')")
    return label.strip(), source, method


def _pool_intervals(summary: dict[str, Any], label: str, draws: Draws) -> None:
    """Replace the Wilson intervals and episode counts of ``label``'s cells, made from every
    episode-draw as if each were an episode, with the pooled ones of its draws."""
    from forte_gym.commands.nav.draws import pooled_stats

    pooled = pooled_stats(draws)
    cells = summary["methods"][label]
    for e, st in cells["envs"].items():
        st.update(n=pooled["envs"][e]["episodes"], sr_ci95=pooled["envs"][e]["sr_ci95"], draws=len(draws.rows))
    cells["overall"].update(n=pooled["overall"]["episodes"], sr_ci95=pooled["overall"]["sr_ci95"], draws=len(draws.rows))
    cells["pooled_draws"] = pooled


def combined_table(entries: list[tuple[str, str, str]]) -> str:
    """The Markdown of ``entries`` (label, source, method) on their common episodes (module docstring)."""
    from forte_gym.commands.nav.draws import load_draws
    from forte_gym.commands.nav.report import TTG_REFERENCE, markdown_table, summarize
    from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS
    from policies.registry import available_methods

    registry = available_methods()
    labelled: list[dict[str, Any]] = []
    episodes: dict[str, set[tuple[str, int]]] = {}
    draws = {}
    for label, source, method in entries:
        if label in episodes:
            raise SystemExit(f"row label {label!r} is used twice")
        draws[label] = load_draws(source, method)
        episodes[label] = set(draws[label].episodes)
        labelled += [dict(r, method=label) for d in draws[label].rows for r in d.values()]
    first, ref = next(iter(episodes.items()))
    for label, eps in episodes.items():
        if eps != ref:
            raise SystemExit(f"row {label!r} holds other episodes than {first!r}: lacks {sorted(ref - eps)[:6]}, "
                             f"adds {sorted(eps - ref)[:6]} (run the missing ones into its folder first)")
    order = {e: i for i, e in enumerate(ENV_IDS + PROBE_ENV_IDS)}  # registration order
    envs = sorted({e for e, _ in ref}, key=lambda e: (order.get(e, len(order)), e))
    labels = [label for label, _, _ in entries]
    reference = next((label for label, _, m in entries if m == TTG_REFERENCE and len(draws[label].rows) == 1), None)
    summary = summarize(labelled, labels, envs, ttg_reference=reference)
    for label in labels:
        if len(draws[label].rows) > 1:
            _pool_intervals(summary, label, draws[label])
    seeds = {e: sorted(s for ee, s in ref if ee == e) for e in envs}
    planners = {label: registry[m].local_planner for label, _, m in entries if m in registry}
    descriptions = {}
    for label, source, m in entries:
        n = len(draws[label].rows)
        pooled = f" ({n} draws pooled: SR over the episode-draws, interval Wilson's on the episodes)" if n > 1 else ""
        descriptions[label] = f"`{m}` from `{source}`{pooled}" + (f": {registry[m].description}" if m in registry else "")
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
