"""The summary of a run folder: ``summary.json`` and ``table.md`` from its episode rows.

Per (method, scenario) and per method over all its scenarios (:func:`episode_stats`):
episodes n, successes, SR % with its Wilson 95 % interval, TTG mean and std over successful
episodes only (s), outcome counts and rates (%), the failed seeds, personal-space time (s)
and intrusions per episode, minimum distances to pedestrians and static obstacles (m), path
length over successes (m) and compute time per control cycle (ms: the mean over cycles, and
the median over episodes of each episode's p95). When the run holds the reference method
(``dwa-plain``), :func:`paired_ttg` compares every other method's TTG with it on the episodes
both finished (same scenario and seed), since the mean TTG over each method's own successes
compares different episodes. ``table.md`` holds the paper's Table I layout (SR % [95 % CI]
and TTG s per scenario, plus the mean SR over scenarios), then the safety, the paired-TTG and
the compute tables per method.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from forte_gym.commands.nav.episode import STAGE_KEYS
from forte_gym.metrics.navigation import PERSONAL_SPACE_RADIUS, wilson_interval

OUTCOME_RATES = {"collision_rate": ("collision_pedestrian", "collision_static"),
                 "collision_pedestrian_rate": ("collision_pedestrian",),
                 "collision_static_rate": ("collision_static",), "timeout_rate": ("timeout",)}

__all__ = ["episode_stats", "summarize", "paired_ttg", "markdown_table", "short_env", "TTG_REFERENCE"]

TTG_REFERENCE = "dwa-plain"  # the method every other one's TTG is paired with

Row = Mapping[str, Any]


def _values(rows: Sequence[Row], col: str) -> list[float]:
    """The non-blank values of column ``col`` as floats."""
    return [float(r[col]) for r in rows if r.get(col, "") not in ("", None)]


def _mean(xs: Sequence[float]) -> float | None:
    return float(np.mean(xs)) if len(xs) else None


def _median(xs: Sequence[float]) -> float | None:
    return float(np.median(xs)) if len(xs) else None


def _compute_times(rows: Sequence[Row]) -> dict[str, dict[str, float | None]]:
    """Per stage: ``mean_ms`` over every control cycle (episode means weighted by steps) and
    ``p95_ms``, the median over episodes of the per-episode p95."""
    out = {}
    for s in STAGE_KEYS:
        timed = [r for r in rows if r.get(f"{s}_mean_ms", "") not in ("", None)]
        steps = np.array([float(r["steps"]) for r in timed])
        means = np.array([float(r[f"{s}_mean_ms"]) for r in timed])
        out[s] = {"mean_ms": float((means * steps).sum() / steps.sum()) if len(timed) else None,
                  "p95_ms": _median(_values(timed, f"{s}_p95_ms"))}
    return out


def episode_stats(rows: Sequence[Row]) -> dict[str, Any]:
    """The statistics of a set of episode rows (module docstring); rates and SR in %."""
    n = len(rows)
    wins = sum(int(r["success"]) for r in rows)
    ttg = [float(r["time_to_goal"]) for r in rows if int(r["success"])]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    lo, hi = wilson_interval(wins, n)
    d_ped, d_static = _values(rows, "min_dist_pedestrian"), _values(rows, "min_dist_static")
    stats: dict[str, Any] = {
        "n": n, "successes": wins, "sr": 100.0 * wins / n, "sr_ci95": [100.0 * lo, 100.0 * hi],
        "ttg_mean": _mean(ttg), "ttg_std": float(np.std(ttg)) if ttg else None, "outcomes": outcomes,
        "seeds_failed": sorted(int(r["seed"]) for r in rows if not int(r["success"])),
    }
    stats.update({k: 100.0 * sum(outcomes.get(o, 0) for o in os) / n for k, os in OUTCOME_RATES.items()})
    stats.update({
        "personal_space_time_mean": _mean(_values(rows, "personal_space_time")),
        "personal_space_intrusions_mean": _mean(_values(rows, "personal_space_intrusions")),
        "min_dist_pedestrian_min": min(d_ped, default=None), "min_dist_pedestrian_median": _median(d_ped),
        "min_dist_static_min": min(d_static, default=None), "min_dist_static_median": _median(d_static),
        "path_length_success_mean": _mean(_values([r for r in rows if int(r["success"])], "path_length")),
        "compute": _compute_times(rows),
    })
    return stats


def paired_ttg(rows: Sequence[Row], method: str, reference: str, envs: Sequence[str]) -> dict[str, Any]:
    """TTG of ``method`` against ``reference`` on the episodes both reached the goal in (same
    scenario and seed): per scenario and pooled, ``n`` shared successes, the two mean TTGs (s)
    and ``ratio`` = method / reference (None without a shared success)."""
    def wins(m: str) -> dict[tuple[str, str], float]:
        return {(r["env"], str(r["seed"])): float(r["time_to_goal"]) for r in rows
                if r["method"] == m and r["env"] in envs and int(r["success"])}

    a, b = wins(method), wins(reference)
    shared = sorted(set(a) & set(b))

    def stats(keys: Sequence[tuple[str, str]]) -> dict[str, Any]:
        ta, tb = _mean([a[k] for k in keys]), _mean([b[k] for k in keys])
        return {"n": len(keys), "ttg": ta, "ttg_reference": tb, "ratio": None if not keys else ta / tb}

    return {"reference": reference, "envs": {e: stats([k for k in shared if k[0] == e]) for e in envs},
            "pooled": stats(shared)}


def summarize(rows: Sequence[Row], methods: Sequence[str], envs: Sequence[str],
              personal_space_radius: float = PERSONAL_SPACE_RADIUS,
              ttg_reference: str | None = TTG_REFERENCE) -> dict[str, Any]:
    """Per method: ``envs`` (per-scenario :func:`episode_stats`), ``overall`` (pooled over its
    scenarios), ``mean_sr`` (mean of the per-scenario SRs, %) and ``median_timing_ms`` (median
    over episodes of the per-episode median stage times). ``personal_space_radius`` (m) is the
    one the rows were made with (recorded, for the caption). With ``ttg_reference`` among
    ``methods``, ``paired_ttg`` holds every other method's :func:`paired_ttg` against it."""
    out: dict[str, Any] = {"personal_space_radius_m": personal_space_radius, "methods": {}}
    for m in methods:
        ms = [r for r in rows if r["method"] == m and r["env"] in envs]
        per_env = {}
        for e in envs:
            rs = [r for r in ms if r["env"] == e]
            if rs:
                per_env[e] = episode_stats(rs)
        out["methods"][m] = {
            "envs": per_env, "overall": episode_stats(ms) if ms else None,
            "mean_sr": _mean([s["sr"] for s in per_env.values()]),
            "median_timing_ms": {s: _median(_values(ms, f"{s}_ms")) for s in STAGE_KEYS} if ms else {},
        }
    if ttg_reference is not None and ttg_reference in methods:
        out["paired_ttg"] = {m: paired_ttg(rows, m, ttg_reference, envs) for m in methods if m != ttg_reference}
    return out


def short_env(env_id: str) -> str:
    """``ForteScenario3-v0`` -> ``S3`` (``ForteCorridor-v0`` -> ``Corridor``)."""
    return env_id.replace("Forte", "").replace("-v0", "").replace("Scenario", "S")


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _sr_cell(s: Mapping[str, Any]) -> str:
    lo, hi = s["sr_ci95"]
    return f"{s['sr']:.0f} [{lo:.0f}, {hi:.0f}]"


def _table_one(summary: Mapping[str, Any], methods: Sequence[str], envs: Sequence[str],
               planners: Mapping[str, str]) -> list[str]:
    head = ("| Local planner | Method | " + " | ".join(f"{short_env(e)} SR % | {short_env(e)} TTG s" for e in envs)
            + " | mean SR % |")
    lines = [head, "|---|---|" + "---:|---:|" * len(envs) + "---:|"]
    for m in methods:
        ms = summary["methods"].get(m, {})
        cells = []
        for e in envs:
            s = ms.get("envs", {}).get(e)
            cells += ["-", "-"] if s is None else [_sr_cell(s), _num(s["ttg_mean"], ".1f")]
        lines.append(f"| {planners.get(m, '--')} | {m} | " + " | ".join(cells) + f" | {_num(ms.get('mean_sr'), '.1f')} |")
    return lines


def _safety_table(summary: Mapping[str, Any], methods: Sequence[str]) -> list[str]:
    lines = ["| Method | episodes | SR % [95 % CI] | collision ped. % | collision static % | timeout % "
             "| in personal space s/ep. | intrusions /ep. | min dist. ped. m (median) | min dist. static m (median) "
             "| path m (successes) |", "|---|" + "---:|" * 10]
    for m in methods:
        s = summary["methods"].get(m, {}).get("overall")
        if s is None:
            continue
        lines.append(
            f"| {m} | {s['n']} | {_sr_cell(s)} | {s['collision_pedestrian_rate']:.0f} | {s['collision_static_rate']:.0f} "
            f"| {s['timeout_rate']:.0f} | {_num(s['personal_space_time_mean'], '.1f')} "
            f"| {_num(s['personal_space_intrusions_mean'], '.1f')} | {_num(s['min_dist_pedestrian_median'], '.2f')} "
            f"| {_num(s['min_dist_static_median'], '.2f')} | {_num(s['path_length_success_mean'], '.1f')} |")
    return lines


def _paired_ttg_table(summary: Mapping[str, Any], envs: Sequence[str]) -> list[str]:
    paired = summary.get("paired_ttg") or {}
    if not paired:
        return []
    lines = ["| Method | " + " | ".join(short_env(e) for e in envs) + " | pooled |", "|---|" + "---:|" * (len(envs) + 1)]

    def cell(p: Mapping[str, Any]) -> str:
        if not p["n"]:
            return "-"
        return f"{p['ttg']:.1f} vs {p['ttg_reference']:.1f} ({100 * (p['ratio'] - 1):+.0f} %, n={p['n']})"

    for m, p in paired.items():
        lines.append(f"| {m} | " + " | ".join(cell(p["envs"][e]) for e in envs) + f" | {cell(p['pooled'])} |")
    ref = next(iter(paired.values()))["reference"]
    return lines + ["", f"TTG s of each method vs {ref} on the episodes both reached the goal in (same scenario "
                    "and seed); n: such episodes. Pooled: the means over all of them.", ""]


def _compute_table(summary: Mapping[str, Any], methods: Sequence[str]) -> list[str]:
    lines = ["| Method | " + " | ".join(STAGE_KEYS) + " |", "|---|" + "---:|" * len(STAGE_KEYS)]
    for m in methods:
        s = summary["methods"].get(m, {}).get("overall")
        if s is None:
            continue
        cells = [f"{_num(s['compute'][k]['mean_ms'], '.1f')} / {_num(s['compute'][k]['p95_ms'], '.1f')}"
                 for k in STAGE_KEYS]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def seeds_caption(seeds: Mapping[str, Sequence[int]] | None) -> str:
    """How the run's episodes were drawn, for the caption: ``"the first N seeds ..."`` or, for
    one contiguous range shared by every scenario, ``"seeds a-b ..."``."""
    lists = {tuple(s) for s in (seeds or {}).values()}
    if len(lists) == 1:
        (s,) = lists
        if s and s[0] != 0 and list(s) == list(range(s[0], s[0] + len(s))):
            return f"seeds {s[0]}-{s[-1]} of each scenario's protocol list"
    return "the first N seeds of each scenario's protocol list"


def markdown_table(summary: Mapping[str, Any], methods: Sequence[str], envs: Sequence[str],
                   planners: Mapping[str, str] | None = None,
                   descriptions: Mapping[str, str] | None = None,
                   seeds: Mapping[str, Sequence[int]] | None = None) -> str:
    """``table.md``: Table I (SR and TTG per scenario), the safety table and the compute table
    per method, with their captions; ``planners``: method -> local-planner column,
    ``descriptions``: method -> legend line."""
    n = sorted({s["n"] for ms in summary["methods"].values() for s in ms.get("envs", {}).values()})
    lines = _table_one(summary, methods, envs, planners or {})
    lines += ["", f"Episodes per cell: {n} ({seeds_caption(seeds)}). SR: % of "
              "episodes reaching the goal, [Wilson 95 % interval]. TTG is the mean over successful episodes only.", ""]
    lines += _safety_table(summary, methods)
    lines += ["", "All scenarios pooled. Distances are surface to surface; personal space: within "
              f"{summary.get('personal_space_radius_m', PERSONAL_SPACE_RADIUS)} m of a pedestrian's surface; an "
              "intrusion is one entry into it; the min distances are the median over episodes of each episode's "
              "minimum.", ""]
    lines += _paired_ttg_table(summary, envs)
    lines += _compute_table(summary, methods)
    lines += ["", "Compute time per control cycle in ms: mean over all cycles / median over episodes of the "
              "per-episode 95th percentile ('-': the method records no stage timings)."]
    if descriptions:
        lines += [""] + [f"- `{m}`: {descriptions[m]}" for m in methods if descriptions.get(m)]
    return "\n".join(lines) + "\n"
