"""``forte-gym eval-nav``: the navigation benchmark (the paper's Table: SR and TTG per scenario).

Runs every (method, env, seed) episode, optionally over ``--workers`` processes, and writes a
numbered run folder (``runs/eval_nav/NNN`` unless ``--out``) holding ``config.json`` (the
resolved configuration of every method), ``episodes.csv`` (one row per episode, appended as
episodes finish), ``summary.json`` and ``table.md`` (SR % and TTG s per scenario, TTG over
successes only, plus the mean SR).

Example::

    forte-gym eval-nav --methods forte-dwa,forte-no-dir,forte-no-tsr,dwa-plain \\
        --envs ForteScenario1-v0,ForteScenario5-v0 --seeds 20 --predictor oracle --workers 2
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

STAGE_KEYS = ("prediction", "transform", "guidance", "local_planner", "total")
CSV_FIELDS = ["method", "env", "seed", "outcome", "success", "time_to_goal", "sim_time", "steps",
              "min_dist_pedestrian", "wall_s"] + [f"{s}_ms" for s in STAGE_KEYS]
DEFAULT_ENVS = ",".join(f"ForteScenario{i}-v0" for i in range(1, 7))
DEFAULT_METHODS = "forte-dwa,forte-no-dir,forte-no-tsr,dwa-plain"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", default=DEFAULT_METHODS, help="comma-separated policies.make_policy names")
    parser.add_argument("--envs", default=DEFAULT_ENVS, help="comma-separated env ids")
    parser.add_argument("--seeds", type=int, default=20, help="episodes per (method, env): seeds seed0 .. seed0+N-1")
    parser.add_argument("--seed0", type=int, default=0, help="first seed")
    parser.add_argument("--predictor", default=None,
                        help="override the predictor of every method that uses one (e.g. oracle, copy-last, ldm)")
    parser.add_argument("--overrides", default="{}",
                        help='JSON dict of ForteConfig overrides for every method, e.g. \'{"tsr": {"d_g": 2.0}}\'')
    parser.add_argument("--env-kwargs", default="{}",
                        help='JSON dict of env config overrides, e.g. \'{"ped_speed_range": [0.5, 0.9]}\'')
    parser.add_argument("--max-steps", type=int, default=None, help="cap on env steps per episode (default: the env's)")
    parser.add_argument("--workers", type=int, default=1, help="processes over episodes")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch threads per worker (forte_gym.threads.set_torch_threads)")
    parser.add_argument("--out", default=None, help="run folder (default: the next runs/eval_nav/NNN)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def next_run_dir(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    nums = [int(p.name) for p in root.iterdir() if p.name.isdigit()]
    d = root / f"{(max(nums) + 1 if nums else 1):03d}"
    d.mkdir()
    return d


def method_overrides(method: str, predictor: str | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The make_policy overrides for ``method``: the global ones plus the predictor override
    (not applied to methods without prediction, e.g. dwa-plain)."""
    from policies import POLICIES

    kw = dict(overrides)
    if predictor is not None and POLICIES[method][1].get("predictor") != "none":
        kw["predictor"] = predictor
    return kw


def run_episode(method: str, env_id: str, seed: int, kw: dict[str, Any], max_steps: int | None,
                torch_threads: int = 1, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """One episode of ``method`` on ``env_id`` with ``reset(seed=seed)``; returns a CSV row."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.threads import set_torch_threads
    from policies import make_policy

    set_torch_threads(torch_threads)  # torch's pool and the predictors' per-forecast thread use
    make_kw = dict(env_kwargs or {})
    if max_steps is not None:
        make_kw["max_episode_steps"] = max_steps
    env = gym.make(env_id, **make_kw)
    policy = make_policy(method, **kw)
    policy.attach_env(env)
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    start, steps, min_dist = True, 0, math.inf
    outcome = None
    while True:
        action, _ = policy.predict({k: v[None] for k, v in obs.items()}, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(action[0])
        steps += 1
        min_dist = min(min_dist, float(info.get("min_dist_pedestrian", math.inf)))
        if terminated or truncated:
            outcome = info.get("outcome") or ("timeout" if truncated else "unknown")
            break
    env.close()
    med = policy.timing_summary()
    success = outcome == "success"
    row = {
        "method": method, "env": env_id, "seed": seed, "outcome": outcome, "success": int(success),
        "time_to_goal": round(float(info["sim_time"]), 3) if success else "",
        "sim_time": round(float(info["sim_time"]), 3), "steps": steps,
        "min_dist_pedestrian": round(min_dist, 4) if math.isfinite(min_dist) else "",
        "wall_s": round(time.perf_counter() - t0, 2),
    }
    row.update({f"{s}_ms": round(med[s], 3) for s in STAGE_KEYS})
    return row


def _run_task(task: tuple) -> dict[str, Any]:
    return run_episode(*task)


def summarize(rows: list[dict[str, Any]], methods: list[str], envs: list[str]) -> dict[str, Any]:
    """Per (method, env): n, SR %, TTG mean/std over successes, outcome counts; per method: mean SR."""
    out: dict[str, Any] = {"methods": {}}
    for m in methods:
        per_env, srs = {}, []
        for e in envs:
            rs = [r for r in rows if r["method"] == m and r["env"] == e]
            if not rs:
                continue
            ttg = [float(r["time_to_goal"]) for r in rs if int(r["success"])]
            outcomes: dict[str, int] = {}
            for r in rs:
                outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
            sr = 100.0 * sum(int(r["success"]) for r in rs) / len(rs)
            srs.append(sr)
            per_env[e] = {"n": len(rs), "sr": sr, "ttg_mean": float(np.mean(ttg)) if ttg else None,
                          "ttg_std": float(np.std(ttg)) if ttg else None, "outcomes": outcomes,
                          "seeds_failed": sorted(int(r["seed"]) for r in rs if not int(r["success"]))}
        ms = [r for r in rows if r["method"] == m]
        timing = {s: float(np.median([float(r[f"{s}_ms"]) for r in ms])) for s in STAGE_KEYS} if ms else {}
        out["methods"][m] = {"envs": per_env, "mean_sr": float(np.mean(srs)) if srs else None,
                             "median_timing_ms": timing}
    return out


def markdown_table(summary: dict[str, Any], methods: list[str], envs: list[str]) -> str:
    """The paper's Table layout: SR (%) and TTG (s) per scenario, and the mean SR."""
    def short(e: str) -> str:
        return e.replace("Forte", "").replace("-v0", "").replace("Scenario", "S")

    head = "| Method | " + " | ".join(f"{short(e)} SR % | {short(e)} TTG s" for e in envs) + " | mean SR % |"
    sep = "|---|" + "---:|---:|" * len(envs) + "---:|"
    lines = [head, sep]
    for m in methods:
        ms = summary["methods"].get(m, {})
        cells = []
        for e in envs:
            r = ms.get("envs", {}).get(e)
            if r is None:
                cells += ["-", "-"]
            else:
                cells += [f"{r['sr']:.0f}", "-" if r["ttg_mean"] is None else f"{r['ttg_mean']:.1f}"]
        mean = ms.get("mean_sr")
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {'-' if mean is None else f'{mean:.1f}'} |")
    n = {r["n"] for ms in summary["methods"].values() for r in ms.get("envs", {}).values()}
    lines.append("")
    lines.append(f"Episodes per cell: {sorted(n)}. TTG is the mean over successful episodes only.")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from policies import POLICIES, make_policy

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    envs = [e.strip() for e in args.envs.split(",") if e.strip()]
    unknown = [m for m in methods if m not in POLICIES]
    if unknown:
        raise SystemExit(f"unknown method(s) {unknown}; available: {sorted(POLICIES)}")
    overrides = json.loads(args.overrides)
    env_kwargs = json.loads(args.env_kwargs)
    kws = {m: method_overrides(m, args.predictor, overrides) for m in methods}
    resolved = {}
    for m in methods:  # build once here: validates every override before any episode runs
        p = make_policy(m, **kws[m])
        resolved[m] = {"overrides": kws[m], "predictor": p.predictor_name, "config": dataclasses.asdict(p.config)}
    out = Path(args.out) if args.out else next_run_dir(Path("runs") / "eval_nav")
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    config = {"command": "eval-nav", "methods": methods, "envs": envs, "seeds": seeds,
              "predictor": args.predictor, "env_kwargs": env_kwargs, "max_steps": args.max_steps, "workers": args.workers,
              "torch_threads": args.torch_threads, "resolved": resolved}
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    # seed-major order: a run stopped early still holds comparable seeds for every method
    tasks = [(m, e, s, kws[m], args.max_steps, args.torch_threads, env_kwargs)
             for s in seeds for e in envs for m in methods]
    rows: list[dict[str, Any]] = []
    csv_path = out / "episodes.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        bar = tqdm(total=len(tasks), desc="eval-nav", disable=args.no_progress)
        if args.workers > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(args.workers) as pool:
                for row in pool.imap_unordered(_run_task, tasks):
                    rows.append(row)
                    writer.writerow(row)
                    fh.flush()
                    bar.update(1)
                    bar.set_postfix_str(f"{row['method']} {row['env']} s{row['seed']}: {row['outcome']}")
        else:
            for t in tasks:
                row = _run_task(t)
                rows.append(row)
                writer.writerow(row)
                fh.flush()
                bar.update(1)
                bar.set_postfix_str(f"{row['method']} {row['env']} s{row['seed']}: {row['outcome']}")
        bar.close()
    summary = summarize(rows, methods, envs)
    summary["run_dir"] = str(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    table = markdown_table(summary, methods, envs)
    (out / "table.md").write_text(table)
    print(table)
    print(f"wrote {out}/(config.json, episodes.csv, summary.json, table.md)")
    return 0
