"""FORTE (MPPI) against FORTE (DWA) and plain DWA on the same protocol episodes (issue 24).

Reads eval-nav ``episodes.csv`` files (any number; rows are keyed by method, scenario and
seed, later files win) and writes, next to ``--out``:

* a Markdown table: success rate per scenario and mean, TTG on shared successes against
  plain DWA (``forte_gym.commands.nav.report.paired_ttg``) and against the straight-line
  reference (|goal - start| - goal tolerance at v_max, plus the 0.25 s ramp to v_max), the
  median local-planner and total cycle times;
* a figure: SR per scenario (bars) and TTG / straight-line reference per scenario.

    python docs/results/mppi/compare.py RUN/episodes.csv REF.csv --out docs/results/mppi/summary
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

SCENARIOS = [f"ForteScenario{i}-v0" for i in range(1, 7)]


def straight_line_ttg(env_id: str) -> float:
    """s: the straight line start -> goal (less the goal tolerance) at v_max, plus the ramp to v_max."""
    import gymnasium as gym

    import forte_gym  # noqa: F401

    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    u = env.unwrapped
    d = float(np.hypot(*(np.asarray(u.goal_world) - np.asarray(info["robot_pose"][:2]))))
    rs = u.robot_spec
    ttg = (d - u.config.goal_tolerance) / rs.v_max + 0.5 * rs.v_max / rs.acc_v
    env.close()
    return ttg


def read_rows(paths: list[str]) -> list[dict[str, str]]:
    rows: dict[tuple[str, str, str], dict[str, str]] = {}
    for p in paths:
        with open(p) as f:
            for r in csv.DictReader(f):
                rows[(r["method"], r["env"], r["seed"])] = r
    return list(rows.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", help="eval-nav episodes.csv files")
    ap.add_argument("--methods", default="forte-mppi,forte-dwa,dwa-plain")
    ap.add_argument("--labels", default="FORTE (MPPI),FORTE (DWA),plain DWA")
    ap.add_argument("--out", required=True, help="output stem: STEM.md and STEM.png")
    args = ap.parse_args()
    from forte_gym.commands.nav.report import paired_ttg

    rows = read_rows(args.csv)
    methods = [m for m in args.methods.split(",") if any(r["method"] == m for r in rows)]
    labels = dict(zip(args.methods.split(","), args.labels.split(",")))
    envs = [e for e in SCENARIOS if any(r["env"] == e for r in rows)]
    ref = {e: straight_line_ttg(e) for e in envs}
    sr: dict[str, dict[str, float]] = {}
    lines = ["| method | " + " | ".join(e.replace("ForteScenario", "S").replace("-v0", "") for e in envs)
             + " | mean SR % | episodes |", "|---|" + "---:|" * (len(envs) + 2)]
    for m in methods:
        sr[m] = {}
        n = 0
        for e in envs:
            rs = [r for r in rows if r["method"] == m and r["env"] == e]
            n += len(rs)
            sr[m][e] = 100.0 * np.mean([int(r["success"]) for r in rs]) if rs else np.nan
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(f"{sr[m][e]:.0f}" for e in envs)
                     + f" | {np.nanmean(list(sr[m].values())):.1f} | {n} |")
    lines += ["", "TTG (s, mean over successes) and its ratio to the straight-line reference:", "",
              "| method | " + " | ".join(e.replace("ForteScenario", "S").replace("-v0", "") for e in envs) + " |",
              "|---|" + "---:|" * len(envs),
              "| straight line | " + " | ".join(f"{ref[e]:.1f}" for e in envs) + " |"]
    ttg: dict[str, dict[str, float]] = {}
    for m in methods:
        ttg[m] = {}
        cells = []
        for e in envs:
            t = [float(r["time_to_goal"]) for r in rows if r["method"] == m and r["env"] == e and int(r["success"])]
            ttg[m][e] = float(np.mean(t)) if t else np.nan
            cells.append(f"{ttg[m][e]:.1f} ({ttg[m][e] / ref[e]:.2f}x)" if t else "-")
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(cells) + " |")
    if "dwa-plain" in methods:
        lines += ["", "Paired TTG against plain DWA (episodes both reached the goal in):", "",
                  "| method | " + " | ".join(e.replace("ForteScenario", "S").replace("-v0", "") for e in envs)
                  + " | pooled |", "|---|" + "---:|" * (len(envs) + 1)]
        for m in methods:
            if m == "dwa-plain":
                continue
            p = paired_ttg(rows, m, "dwa-plain", envs)
            cell = lambda s: "-" if not s["n"] else f"{s['ttg']:.1f} vs {s['ttg_reference']:.1f} ({s['ratio']:.2f}x, n={s['n']})"  # noqa: E731
            lines.append(f"| {labels.get(m, m)} | " + " | ".join(cell(p["envs"][e]) for e in envs)
                         + f" | {cell(p['pooled'])} |")
    lines += ["", "Median over episodes of the per-episode median cycle time (ms):", "",
              "| method | local planner | total (FORTE control step) |", "|---|---:|---:|"]
    for m in methods:
        lp = [float(r["local_planner_ms"]) for r in rows if r["method"] == m and r["local_planner_ms"]]
        tot = [float(r["total_ms"]) for r in rows if r["method"] == m and r["total_ms"]]
        if lp:
            lines.append(f"| {labels.get(m, m)} | {np.median(lp):.1f} | {np.median(tot):.1f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    x = np.arange(len(envs))
    wdt = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        ax[0].bar(x + (i - (len(methods) - 1) / 2) * wdt, [sr[m][e] for e in envs], wdt, label=labels.get(m, m))
        ax[1].bar(x + (i - (len(methods) - 1) / 2) * wdt, [ttg[m][e] / ref[e] for e in envs], wdt,
                  label=labels.get(m, m))
    names = [e.replace("ForteScenario", "S").replace("-v0", "") for e in envs]
    for a in ax:
        a.set_xticks(x, names)
    ax[0].axhline(80, color="k", lw=0.8, ls="--")
    ax[0].set_ylabel("success rate %")
    ax[0].set_ylim(0, 125)
    ax[1].axhline(1.15, color="k", lw=0.8, ls="--")
    ax[1].set_ylabel("TTG / straight-line TTG (successes)")
    ax[0].legend(fontsize=7, loc="upper center", ncol=3)
    fig.suptitle("oracle forecast, wide grid, 2 s forecast; protocol seeds")
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)


if __name__ == "__main__":
    main()
