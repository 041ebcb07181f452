"""``forte-gym nav-report``: the navigation report of eval-nav run folders: a table, paired
comparisons, or the generated tables of a Markdown file brought up to date.

Rows are ``--row LABEL=SOURCE[:METHOD]``: SOURCE a run folder (one draw), an ``eval-nav --draws``
folder (its draws), folders joined with ``+`` into one draw (the halves of a seed list run apart)
or draws listed with ``;`` (:func:`forte_gym.commands.nav.draws.parse_source`); METHOD, the
method name in the folders, may be left out when they hold one method (a METHOD is told from a
path by not containing '/'). Every row is read by :func:`forte_gym.commands.nav.draws.load_draws`,
and every row must hold exactly the same (scenario, seed) episodes; a row that differs is
refused with the episodes it lacks or adds. Three reports:

* the **table** (default): the rows side by side in the layout of eval-nav's ``table.md``
  (Table I: SR % [Wilson 95 %] and TTG s per scenario; then the safety table, each row's TTG
  paired with the ``dwa-plain`` row's when there is one, and the compute table), each under its
  own label. A row of several draws of a sampling method pools its SR over the episode-draws,
  its interval Wilson's on the episodes. ``--out FILE.md`` writes it (and the rows beside it as
  ``.json``) instead of printing it.
* ``--compare``: the pooled success rates of the rows (per scenario, the mean with its interval,
  each draw's mean, the episodes that end differently across draws), then every later row
  paired with the first on the same episodes: per scenario and over all, the episodes where
  each row does better, the exact sign test on them and the difference in points. Printed, and
  with ``--out FILE.md`` written with the statistics beside it as ``.json``.
* ``--update FILE.md``: regenerate the generated tables of a Markdown file from the committed
  run folders (:func:`forte_gym.commands.nav.blocks.update_markdown`); ``--check`` writes
  nothing and exits 1 when a table would change.

Examples::

    forte-gym nav-report --out docs/results/table_I.md \\
        --row "FORTE (DWA), LDM=runs/eval_nav/ldm20_fix:forte-dwa" \\
        --row "SCOPE=runs/eval_nav/table20:scope-rt" --row "plain DWA=runs/eval_nav/table20:dwa-plain"
    forte-gym nav-report --compare --row "default=runs/inv20_default" \\
        --row "cv-track=docs/results/ldm_vs_cvtrack/inv20_cv;docs/results/ldm_vs_cvtrack/inv20_cv_tsr1"
    forte-gym nav-report --update README.md --check
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from forte_gym.commands.nav.draws import Draws

Row = tuple[str, str, "str | None"]  # (label, source, method or None: the folders' only method)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--row", action="append", default=[], metavar="LABEL=SOURCE[:METHOD]",
                   help="a row: LABEL (its name in the report) = run folder(s) (';' between draws, '+' joins "
                        "folders into one draw) : method name in them (repeatable)")
    p.add_argument("--compare", action="store_true",
                   help="pooled success rates and every row paired with the first (sign test) instead of the table")
    p.add_argument("--out", default=None, help="write the Markdown here and a .json beside it (the table: its rows; "
                   "--compare: the statistics)")
    p.add_argument("--update", action="append", default=[], metavar="FILE.md",
                   help="regenerate the generated tables of this Markdown file from their run folders (repeatable)")
    p.add_argument("--check", action="store_true", help="with --update: write nothing, exit 1 if a table would change")


def parse_row(spec: str) -> Row:
    """``"LABEL=SOURCE[:METHOD]"`` -> (label, source, method or None); a METHOD is told from a
    path by not containing '/'."""
    label, sep, rest = spec.partition("=")
    if not (sep and label.strip() and rest):
        raise SystemExit(f"--row {spec!r} is not LABEL=FOLDER:METHOD (or LABEL=FOLDER when its folders hold one "
                         "method), e.g. 'SCOPE=runs/eval_nav/table20:scope-rt'")
    source, sep2, method = rest.rpartition(":")
    if not sep2 or "/" in method or not source or not method:
        return label.strip(), rest, None
    return label.strip(), source, method


def load_rows(rows: list[Row]) -> dict[str, Draws]:
    """The draws of every row by label (:func:`forte_gym.commands.nav.draws.load_draws`),
    checked to hold the same episodes as the first row."""
    from forte_gym.commands.nav.draws import load_draws

    draws: dict[str, Draws] = {}
    for label, source, method in rows:
        if label in draws:
            raise SystemExit(f"row label {label!r} is used twice")
        draws[label] = load_draws(source, method)
    first, ref = next(iter(draws.items()))
    for label, d in draws.items():
        eps, want = set(d.episodes), set(ref.episodes)
        if eps != want:
            raise SystemExit(f"row {label!r} holds other episodes than {first!r}: lacks {sorted(want - eps)[:6]}, "
                             f"adds {sorted(eps - want)[:6]} (run the missing ones into its folder first)")
    return draws


def _method_of(draws: Draws) -> str:
    """The method name of a row (the one its folders hold when the row left it out)."""
    return draws.method or next(iter(draws.rows[0].values()))["method"]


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


def combined_table(rows: list[Row]) -> str:
    """The Markdown table of ``rows`` (label, source, method) on their common episodes (module docstring)."""
    from forte_gym.commands.nav.report import TTG_REFERENCE, markdown_table, summarize
    from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS
    from policies.registry import available_methods

    registry = available_methods()
    draws = load_rows(rows)
    methods = {label: _method_of(d) for label, d in draws.items()}
    labelled = [dict(r, method=label) for label, d in draws.items() for draw in d.rows for r in draw.values()]
    ref = next(iter(draws.values())).episodes
    order = {e: i for i, e in enumerate(ENV_IDS + PROBE_ENV_IDS)}  # registration order
    envs = sorted({e for e, _ in ref}, key=lambda e: (order.get(e, len(order)), e))
    labels = list(draws)
    reference = next((label for label in labels if methods[label] == TTG_REFERENCE and len(draws[label].rows) == 1),
                     None)
    summary = summarize(labelled, labels, envs, ttg_reference=reference)
    for label in labels:
        if len(draws[label].rows) > 1:
            _pool_intervals(summary, label, draws[label])
    seeds = {e: sorted(s for ee, s in ref if ee == e) for e in envs}
    planners = {label: registry[m].local_planner for label, m in methods.items() if m in registry}
    descriptions = {}
    for label, source, _ in rows:
        m, n = methods[label], len(draws[label].rows)
        pooled = f" ({n} draws pooled: SR over the episode-draws, interval Wilson's on the episodes)" if n > 1 else ""
        descriptions[label] = f"`{m}` from `{source}`{pooled}" + (f": {registry[m].description}" if m in registry else "")
    return markdown_table(summary, labels, envs, planners=planners, descriptions=descriptions, seeds=seeds)


def compare(rows: list[Row]) -> tuple[str, dict]:
    """The Markdown and the statistics of the ``--compare`` report of ``rows`` (module docstring)."""
    from forte_gym.commands.nav.draws import (
        markdown_comparison,
        markdown_pooled,
        paired_comparison,
        pooled_stats,
    )

    draws = load_rows(rows)
    labels = list(draws)
    pooled = {label: pooled_stats(d) for label, d in draws.items()}
    first = labels[0]
    paired = {label: paired_comparison(draws[label], draws[first]) for label in labels[1:]}
    parts = [markdown_pooled(pooled)] + [markdown_comparison(label, first, paired[label]) for label in labels[1:]]
    sources = {label: source for label, source, _ in rows}
    return "\n".join(parts), {"rows": sources, "pooled": pooled, "paired_with_first": paired}


def update(paths: list[str], check: bool) -> int:
    """``--update``: regenerate (``check``: only compare) the generated tables of each file."""
    from forte_gym.commands.nav.blocks import update_markdown

    stale = 0
    for path in paths:
        changed = update_markdown(path, check=check)
        stale += len(changed)
        verb = "would change" if check else "updated"
        print(f"{path}: " + (f"{len(changed)} table(s) {verb}: " + ", ".join(changed) if changed else "up to date"))
    return 1 if check and stale else 0


def _write(out: str, table: str, sidecar: dict) -> Path:
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(table)
    path.with_suffix(".json").write_text(json.dumps(sidecar, indent=2))
    return path


def run(args: argparse.Namespace) -> int:
    if args.update:
        if args.row or args.compare or args.out:
            raise SystemExit("nav-report: --update regenerates a file's own tables; leave out --row, --compare, --out")
        return update(args.update, args.check)
    if args.check:
        raise SystemExit("nav-report: --check goes with --update FILE.md")
    if not args.row:
        raise SystemExit("nav-report: give rows (--row LABEL=SOURCE[:METHOD], repeatable) or --update FILE.md")
    rows = [parse_row(s) for s in args.row]
    if args.compare:
        table, stats = compare(rows)
        print(table)
        if args.out:
            path = _write(args.out, table, stats)
            print(f"wrote {path} and {path.with_suffix('.json')}")
        return 0
    table = combined_table(rows)
    if args.out:
        print(f"wrote {_write(args.out, table, {'rows': args.row})}")
    else:
        print(table)
    return 0
