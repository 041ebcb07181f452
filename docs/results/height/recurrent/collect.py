"""The recurrent HEIGHT-style runs of docs/baselines.md (issue 26): for every ``train-height``
run folder given, its ``eval_log.csv``, ``config.json`` and training rollouts' curve
(``rollouts.csv``) are copied to ``docs/results/height/recurrent/<name>/``; the figures
``learning_curve.png`` (the first run: held-out evaluations and training episodes) and
``runs.png`` (all runs side by side) are drawn from those copies.

    python docs/results/height/recurrent/collect.py runs/height_rec runs/height_rec_vf0 runs/height_rec_lr5e-5
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from baselines.height.plots import (
    keep_run_records,
    plot_learning_curve,
    plot_run_comparison,
    read_eval_log,
)

HERE = Path(__file__).resolve().parent


def label(name: str, cfg: dict) -> str:
    t = cfg["train"]
    vf = f"vf clip {t['clip_range_vf']:g}" if t.get("clip_range_vf") else "vf unclipped"
    return f"{name}: {t['n_envs']}x{t['n_steps']}, lr {t['lr']:g}, {vf}"


def main(run_dirs: list[str]) -> None:
    names = []
    for run in map(Path, run_dirs):
        keep_run_records(run, HERE / run.name)
        names.append(run.name)
    first = HERE / names[0]
    plot_learning_curve(first / "eval_log.csv", HERE / "learning_curve.png",
                        title=f"HEIGHT-style RecurrentPPO ({names[0]})", rollouts=read_eval_log(first / "rollouts.csv"))
    runs = {label(n, json.loads((HERE / n / "config.json").read_text())): (HERE / n / "eval_log.csv",
                                                                            HERE / n / "rollouts.csv")
            for n in names}
    plot_run_comparison(runs, HERE / "runs.png", title="HEIGHT-style RecurrentPPO (LSTM 128): three runs")


if __name__ == "__main__":
    main(sys.argv[1:])
