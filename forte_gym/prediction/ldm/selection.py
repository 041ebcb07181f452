"""Checkpoint selection of the LDM's denoiser stage: which validated snapshot to ship.

Whole-grid IoU is dominated by walls and by cells that stay where they are, so a checkpoint
that copies the last scan well scores high while forecasting no motion. The planners need the
cells that *become* occupied. The selection metrics here read the validation rows that
``Trainer._val_callback`` writes to ``val_log.csv`` (the motion figures of
``forte_gym.metrics.prediction.motion_counts`` on validation windows):

* ``"new_f1@0.2_5"`` (the default of ``TrainConfig.select_metric``): the harmonic mean of new-cell
  recall and new-cell precision at threshold 0.2 and k = 5, so a forecast that marks everything
  (recall 1, precision near 0) does not win;
* any column of the log by name, e.g. ``"new_recall@0.2_5"`` or ``"iou_6_10"`` (the former
  criterion), higher is better;
* ``"final"``: no selection, the last EMA is shipped (the behaviour before).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["DEFAULT_SELECT_METRIC", "selection_score", "select_checkpoint"]

DEFAULT_SELECT_METRIC = "new_f1@0.2_5"


def _num(row: Mapping[str, Any], key: str) -> float:
    try:
        v = float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")
    return v


def selection_score(row: Mapping[str, Any], metric: str = DEFAULT_SELECT_METRIC) -> float:
    """The score of one validation row under ``metric`` (higher is better; nan when missing)."""
    if metric.startswith("new_f1@"):
        rest = metric[len("new_f1@"):]
        r, p = _num(row, f"new_recall@{rest}"), _num(row, f"new_precision@{rest}")
        if math.isnan(r) or math.isnan(p):
            return float("nan")
        return 0.0 if r + p <= 0 else 2 * r * p / (r + p)
    return _num(row, metric)


def select_checkpoint(rows: Iterable[Mapping[str, Any]], metric: str = DEFAULT_SELECT_METRIC) -> Mapping[str, Any] | None:
    """The row with the highest ``selection_score`` (the latest of equal ones: the longer-trained
    snapshot); None when no row has the metric. ``metric="final"`` returns the last row."""
    rows = list(rows)
    if metric == "final":
        return rows[-1] if rows else None
    best, best_score = None, -math.inf
    for row in rows:
        s = selection_score(row, metric)
        if not math.isnan(s) and s >= best_score:
            best, best_score = row, s
    return best
