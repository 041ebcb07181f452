"""The HEIGHT-style training configurations of docs/baselines.md side by side.

For every run folder of ``train-height`` given, its ``eval_log.csv`` and ``config.json`` and
the training rollouts' curve (``rollouts.csv``, from SB3's ``progress.csv``) are copied to
``docs/results/height/<name>/``; the figure ``docs/results/height/training_runs.png`` is drawn
from those copies (so it redraws without the run folders, which are not committed).

    python docs/results/height/compare_runs.py runs/height16_n64 runs/height16s runs/height_ft \
        runs/height_dense runs/height_cont
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from baselines.height.plots import keep_run_records, plot_run_comparison

HERE = Path(__file__).resolve().parent


def label(cfg: dict) -> str:
    t = cfg["train"]
    batch = t["n_envs"] * t["n_steps"]
    init = f", from {Path(t['init_from']).name}" if t.get("init_from") else ""
    return (f"{t['action']}, {t['n_envs']}x{t['n_steps']}, {t['n_minibatches']} x {batch // t['n_minibatches']}, "
            f"lr {t['lr']:g}{init}")


def main(run_dirs: list[str]) -> None:
    for run in map(Path, run_dirs):
        keep_run_records(run, HERE / run.name)
    runs = {}
    for d in sorted(p for p in HERE.iterdir() if (p / "config.json").is_file()):
        cfg = json.loads((d / "config.json").read_text())
        runs[f"{d.name}: {label(cfg)}"] = (d / "eval_log.csv", d / "rollouts.csv")
    print(plot_run_comparison(runs, HERE / "training_runs.png"))


if __name__ == "__main__":
    main(sys.argv[1:])
