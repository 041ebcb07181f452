"""Several draws of a stochastic method on the same episodes: pooled success rates and paired tests.

A run of a method that samples (FORTE with the LDM draws N_s noise samples per forecast) is one
*draw* of that noise: deterministic for its seed, but a second seed is as valid a run as the
first, and on 60 episodes two draws of the same configuration differed by 12-13 points
(``docs/navigation.md``). A comparison of two configurations then needs several draws of each on
the same episodes, pooled, and a test paired on the episodes.

* ``eval-nav --draws N`` runs draws 0..N-1 into ``OUT/draw0`` .. ``OUT/draw{N-1}``, each a
  plain, resumable run folder; draw k runs with ``ForteConfig.seed`` shifted by k
  (:func:`draw_overrides`; draw 0 is exactly the run without ``--draws``), and ``OUT/draws.json``
  / ``OUT/draws.md`` hold :func:`pooled_stats` per method.
* A *source* names the draws of one row (:func:`parse_source`): a draws folder (its ``draw<k>``
  subfolders), a plain run folder (one draw), ``A+B`` (folders joined into one draw: the two
  halves of a seed list run apart) and ``S1;S2`` (a list of draws).
* :func:`pooled_stats`: per scenario and over all, the SR of every draw, the pooled SR over the
  episode-draws, how many episodes end differently in two draws, and a 95 % interval that is
  Wilson's on the *episodes* with each episode's mean success over the draws. Draws of one
  episode are not independent trials, so the interval does not shrink with the number of draws:
  it is the interval one draw would have, conservative for the pooled mean (a bootstrap over
  episodes would be narrower but says nothing at 0 or 100 %).
* :func:`paired_comparison`: per episode the mean success over each row's draws; the episodes
  where one row's mean is higher, the exact two-sided sign test on them, and the mean
  difference in points with its normal 95 % interval over episodes.
"""
from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forte_gym.commands.nav.report import short_env
from forte_gym.metrics.navigation import Z_95, wilson_interval

__all__ = ["DRAWS_JSON", "DRAWS_MD", "Draws", "draw_dir", "draw_overrides", "draw_folders", "parse_source",
           "read_method_rows", "load_draws", "pooled_stats", "paired_comparison", "sign_test_p",
           "markdown_pooled", "markdown_comparison", "write_draws_report"]

DRAW_PREFIX = "draw"
DRAWS_JSON, DRAWS_MD = "draws.json", "draws.md"

Key = tuple[str, int]  # (env, seed)


def draw_dir(out: Path, k: int) -> Path:
    """The run folder of draw ``k`` in the draws folder ``out``."""
    return Path(out) / f"{DRAW_PREFIX}{k}"


def draw_overrides(overrides: Mapping[str, Any], k: int) -> dict[str, Any]:
    """The ``--overrides`` of draw ``k``: ``ForteConfig.seed`` (the seed of the forecast sampler's
    noise; 0 unless ``overrides`` sets it) shifted by ``k``. Draw 0 keeps ``overrides``
    unchanged, so it is the run without ``--draws``."""
    out = dict(overrides)
    if k:
        out["seed"] = int(overrides.get("seed", 0)) + k
    return out


def draw_folders(folder: Path) -> list[Path]:
    """The draws of one folder: its ``draw0``, ``draw1``, ... subfolders in order (a draws
    folder), else the folder itself (one draw)."""
    folder = Path(folder)
    subs = sorted((p for p in folder.glob(f"{DRAW_PREFIX}*") if p.name[len(DRAW_PREFIX):].isdigit() and p.is_dir()),
                  key=lambda p: int(p.name[len(DRAW_PREFIX):]))
    return subs or [folder]


def parse_source(text: str) -> list[list[Path]]:
    """``"A;B+C"`` -> [[A], [B, C]]: the draws of a row, each the folders joined into it; a draws
    folder expands to its draws (module docstring)."""
    draws: list[list[Path]] = []
    for spec in (s.strip() for s in text.split(";")):
        if not spec:
            continue
        parts = [Path(p.strip()) for p in spec.split("+") if p.strip()]
        if len(parts) == 1:
            draws += [[d] for d in draw_folders(parts[0])]
        else:
            draws.append(parts)
    if not draws:
        raise SystemExit(f"no run folder in {text!r}")
    return draws


def read_method_rows(folder: Path, method: str | None) -> list[dict[str, str]]:
    """The episode rows of ``method`` (None: the folder's only method) in ``folder``'s
    episodes.csv, read only; a partial last line of a run still writing is skipped."""
    from forte_gym.commands.nav.episode import CSV_FIELDS

    path = Path(folder) / "episodes.csv"
    if not path.exists():
        raise SystemExit(f"{path} does not exist")
    with path.open(newline="") as fh:  # a cut-off row lacks its last column
        rows = [r for r in csv.DictReader(fh) if r.get(CSV_FIELDS[-1]) is not None]
    if method is None:
        names = sorted({r["method"] for r in rows})
        if len(names) != 1:
            raise SystemExit(f"{path} holds methods {names}: name one (SOURCE:METHOD)")
        method = names[0]
    rows = [r for r in rows if r.get("method") == method]
    if not rows:
        raise SystemExit(f"{path} has no rows of method {method!r}")
    return rows


@dataclass
class Draws:
    """The draws of one row: ``rows[d][(env, seed)]`` is draw d's CSV row of that episode."""

    method: str | None
    rows: list[dict[Key, dict[str, str]]]

    @property
    def episodes(self) -> list[Key]:
        return sorted(self.rows[0])

    def success(self) -> dict[Key, np.ndarray]:
        """Per episode: its success (0/1) in every draw."""
        return {k: np.array([int(d[k]["success"]) for d in self.rows]) for k in self.episodes}


def load_draws(source: str, method: str | None = None) -> Draws:
    """The draws that ``source`` names (:func:`parse_source`), checked to hold the same episodes."""
    rows: list[dict[Key, dict[str, str]]] = []
    for folders in parse_source(source):
        draw: dict[Key, dict[str, str]] = {}
        for f in folders:
            for r in read_method_rows(f, method):
                key = (r["env"], int(r["seed"]))
                if key in draw:
                    raise SystemExit(f"{f}: episode {key} is already in another folder of the same draw")
                draw[key] = r
        rows.append(draw)
    ref = set(rows[0])
    for i, d in enumerate(rows[1:], 1):
        if set(d) != ref:
            raise SystemExit(f"draw {i} of {source!r} holds other episodes than draw 0: lacks "
                             f"{sorted(ref - set(d))[:6]}, adds {sorted(set(d) - ref)[:6]}")
    return Draws(method, rows)


def _stats(success: Mapping[Key, np.ndarray]) -> dict[str, Any]:
    s = np.stack(list(success.values()))  # (episodes, draws)
    n, d = s.shape
    per_episode = s.mean(axis=1)
    lo, hi = wilson_interval(float(per_episode.sum()), n)
    per_draw = 100.0 * s.mean(axis=0)
    return {"episodes": n, "draws": d, "successes": int(s.sum()), "sr": 100.0 * float(s.mean()),
            "sr_ci95": [100.0 * lo, 100.0 * hi], "sr_per_draw": per_draw.tolist(),
            "sr_draw_sd": float(per_draw.std(ddof=1)) if d > 1 else None,
            "episodes_differing": int(np.count_nonzero(s.min(axis=1) != s.max(axis=1)))}


def pooled_stats(draws: Draws) -> dict[str, Any]:
    """Per scenario (``envs``) and over all (``overall``) the pooled statistics of the module
    docstring; ``mean_sr`` is the mean over scenarios of the pooled SR and ``mean_sr_per_draw``
    the same mean for each draw (Table I's "mean SR %")."""
    success = draws.success()
    envs = sorted({e for e, _ in success})
    per_env = {e: _stats({k: v for k, v in success.items() if k[0] == e}) for e in envs}
    per_draw = np.mean([per_env[e]["sr_per_draw"] for e in envs], axis=0)
    return {"method": draws.method, "envs": per_env, "overall": _stats(success),
            "mean_sr": float(np.mean([per_env[e]["sr"] for e in envs])), "mean_sr_per_draw": per_draw.tolist()}


def sign_test_p(wins: int, losses: int) -> float:
    """Exact two-sided sign test of ``wins`` against ``losses`` (ties left out); 1.0 with none."""
    from scipy.stats import binomtest

    n = wins + losses
    return float(binomtest(wins, n, 0.5).pvalue) if n else 1.0


def _paired(a: Mapping[Key, np.ndarray], b: Mapping[Key, np.ndarray]) -> dict[str, Any]:
    keys = sorted(a)
    diff = np.array([a[k].mean() - b[k].mean() for k in keys])
    wins, losses = int(np.count_nonzero(diff > 0)), int(np.count_nonzero(diff < 0))
    half = Z_95 * diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    mean = 100.0 * float(diff.mean())
    return {"episodes": len(keys), "sr_a": 100.0 * float(np.mean([a[k].mean() for k in keys])),
            "sr_b": 100.0 * float(np.mean([b[k].mean() for k in keys])), "diff": mean,
            "diff_ci95": [mean - 100.0 * half, mean + 100.0 * half], "a_better": wins, "b_better": losses,
            "p_sign": sign_test_p(wins, losses)}


def paired_comparison(a: Draws, b: Draws) -> dict[str, Any]:
    """Row ``a`` against row ``b`` on the same episodes (module docstring), per scenario and over
    all. ``a_better``: episodes whose mean success over a's draws is above b's."""
    sa, sb = a.success(), b.success()
    if set(sa) != set(sb):
        raise SystemExit(f"the two rows hold other episodes: only in the first {sorted(set(sa) - set(sb))[:6]}, "
                         f"only in the second {sorted(set(sb) - set(sa))[:6]}")
    envs = sorted({e for e, _ in sa})
    return {"envs": {e: _paired({k: v for k, v in sa.items() if k[0] == e}, {k: v for k, v in sb.items() if k[0] == e})
                     for e in envs}, "overall": _paired(sa, sb)}


def markdown_pooled(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """One table: per labelled row, the pooled SR per scenario, the mean, each draw's mean and
    the episodes that end differently across draws."""
    envs = sorted({e for st in rows.values() for e in st["envs"]})
    lines = ["| row | draws | " + " | ".join(f"{short_env(e)} SR %" for e in envs)
             + " | mean SR % [95 %] | mean SR % per draw | episodes differing |",
             "|---|---:|" + "---:|" * len(envs) + "---:|---|---:|"]
    for label, st in rows.items():
        o = st["overall"]
        cells = [f"{st['envs'][e]['sr']:.1f}" if e in st["envs"] else "-" for e in envs]
        lo, hi = o["sr_ci95"]
        lines.append(f"| {label} | {o['draws']} | " + " | ".join(cells) + f" | {st['mean_sr']:.1f} [{lo:.0f}, {hi:.0f}] | "
                     + " / ".join(f"{x:.1f}" for x in st["mean_sr_per_draw"]) + f" | {o['episodes_differing']} |")
    lines += ["", "SR pooled over every draw of every episode; the interval is Wilson's on the episodes, each counted "
              "by its mean success over the draws (as wide as one draw's: conservative). Episodes differing: those "
              "that end differently in two of the row's draws."]
    return "\n".join(lines) + "\n"


def markdown_comparison(label_a: str, label_b: str, cmp: Mapping[str, Any]) -> str:
    """One table: row a against row b per scenario and over all."""
    lines = [f"| {label_a} vs {label_b} | episodes | SR % a | SR % b | a - b, points [95 %] | a better | b better | sign test p |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, c in [*((short_env(e), c) for e, c in cmp["envs"].items()), ("all", cmp["overall"])]:
        lo, hi = c["diff_ci95"]
        lines.append(f"| {name} | {c['episodes']} | {c['sr_a']:.1f} | {c['sr_b']:.1f} | {c['diff']:+.1f} [{lo:+.0f}, {hi:+.0f}] "
                     f"| {c['a_better']} | {c['b_better']} | {c['p_sign']:.3f} |")
    lines += ["", "Paired on the episodes: each episode's mean success over a row's draws; 'a better': episodes where "
              "a's mean is higher. The sign test counts those episodes; the interval is normal over episodes "
              "(mean over scenarios = the 'all' row when every scenario has the same episodes)."]
    return "\n".join(lines) + "\n"


def write_draws_report(out: Path, methods: Sequence[str]) -> str:
    """``out/draws.json`` and ``out/draws.md`` for every method of the draws folder ``out``."""
    source = str(out)
    stats = {m: pooled_stats(load_draws(source, m)) for m in methods}
    (Path(out) / DRAWS_JSON).write_text(json.dumps({"draws": [str(p) for p in draw_folders(out)],
                                                    "methods": stats}, indent=2))
    table = markdown_pooled(stats)
    (Path(out) / DRAWS_MD).write_text(table)
    return table
