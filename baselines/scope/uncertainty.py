"""SO-SCOPE's statistical uncertainty estimate: per-probability entropy tables.

SO-SCOPE is deterministic, so it has no sample spread; SCOPE's navigation stack
(TempleRAIL ``scope_nav/src/scope_costmap_data_pub.py``) instead looks each cell's entropy up
from a table precomputed offline per forecast step: the predicted probability falls in one of
15 equal bins of [0, 1] (edges ``linspace(0, 1, 16)``, a bin holds p <= its upper edge) and
the cell gets that bin's entropy; cells with entropy >= 0.1 become uncertain costs.

The published tables hold the entropy of a truncated-normal / skew-Cauchy fit to SCOPE's
sampled probabilities per bin. Here a table entry is the binary entropy (bits) of how often
the cells whose prediction fell in that bin are occupied in the ground truth
(:func:`fit_entropy_table`, run on validation windows after training and stored in the weights'
JSON as ``meta["entropy_table"]``): the same kind of per-probability lookup, with the
calibrated occupancy frequency as its statistic. Weights without a table fall back to the
binary entropy of the predicted probability itself.
"""
from __future__ import annotations

import numpy as np

N_BINS = 15
BIN_EDGES = np.linspace(0.0, 1.0, N_BINS + 1)


def binary_entropy(p: np.ndarray) -> np.ndarray:
    """H(p) = -p log2 p - (1 - p) log2 (1 - p) in bits, elementwise (0 at p = 0 or 1)."""
    p = np.clip(np.asarray(p, np.float64), 1e-12, 1 - 1e-12)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def probability_bin(probs: np.ndarray) -> np.ndarray:
    """Index (0..14) of the bin each probability falls in (p <= upper edge, as published)."""
    return np.clip(np.searchsorted(BIN_EDGES[1:], np.asarray(probs), side="left"), 0, N_BINS - 1)


def fit_entropy_table(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-step table (tau, 15) from forecasts and ground truth, both (N, tau, H, W): entry (k, b)
    is the binary entropy of the occupied fraction of truth among cells of step k whose
    prediction fell in bin b (a bin without cells gets the entropy of its centre)."""
    pred, truth = np.asarray(pred), np.asarray(truth) > 0.5
    tau = pred.shape[1]
    centres = 0.5 * (BIN_EDGES[:-1] + BIN_EDGES[1:])
    table = np.empty((tau, N_BINS))
    for k in range(tau):
        bins = probability_bin(pred[:, k]).ravel()
        count = np.bincount(bins, minlength=N_BINS)
        occ = np.bincount(bins, weights=truth[:, k].ravel().astype(np.float64), minlength=N_BINS)
        freq = np.where(count > 0, occ / np.maximum(count, 1), centres)
        table[k] = binary_entropy(freq)
    return table


class EntropyTable:
    """Look-up of the per-cell entropy (bits) of a (tau, H, W) forecast from a (tau_table, 15) table
    (steps past the table's last use its last row); ``table=None``: the binary entropy of p."""

    def __init__(self, table: np.ndarray | None = None) -> None:
        self.table = None if table is None else np.asarray(table, np.float64).reshape(-1, N_BINS)

    @classmethod
    def from_meta(cls, meta: dict) -> EntropyTable:
        return cls(meta.get("entropy_table"))

    def lookup(self, probs: np.ndarray) -> np.ndarray:
        """(tau, H, W) probabilities -> (tau, H, W) float32 entropy in bits."""
        probs = np.asarray(probs)
        if self.table is None:
            return binary_entropy(probs).astype(np.float32)
        rows = np.minimum(np.arange(len(probs)), len(self.table) - 1)
        return self.table[rows[:, None, None], probability_bin(probs)].astype(np.float32)
