"""OGM prediction metrics per future step (paper Sec. VI-B, Fig. 4): IoU, SSIM, NMI.

* IoU: |pred > thr AND gt > 0.5| / |pred > thr OR gt > 0.5| with the forecast thresholded at
  ``threshold`` (0.5 by default; stated in every table). Two empty maps agree perfectly: 1.
* SSIM: ``skimage.metrics.structural_similarity`` on the probability maps with
  ``data_range=1`` (fixed, so constant maps are well defined: identical maps give 1).
* NMI: ``skimage.metrics.normalized_mutual_information`` (Studholme, (H(A)+H(B))/H(A,B), in
  [1, 2], ``bins``=100 by default). When both maps are constant the joint entropy is 0 and
  the ratio undefined: we return 2 (maximal) if they are equal and 1 (no shared
  information) if not; when only one is constant skimage already gives 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from skimage.metrics import normalized_mutual_information, structural_similarity

METRICS = ("iou", "ssim", "nmi")


def occupied(x: np.ndarray, threshold: float = 0.5, inclusive: bool = False) -> np.ndarray:
    """The cells of ``x`` that count as occupied: above ``threshold`` (``inclusive``: at or above)."""
    x = np.asarray(x)
    return x >= threshold if inclusive else x > threshold


def occupancy_counts(pred: np.ndarray, target: np.ndarray, threshold: float = 0.5,
                     inclusive: bool = False) -> np.ndarray:
    """(2, ...) [intersection, union] of the occupied cells of the forecast (``threshold``) and of
    the ground truth (0.5) over the last two axes; ``inclusive`` as :func:`occupied`."""
    p = occupied(pred, threshold, inclusive)
    g = occupied(target, 0.5, inclusive)
    return np.stack([(p & g).sum(axis=(-2, -1)), (p | g).sum(axis=(-2, -1))]).astype(np.float64)


def iou(pred: np.ndarray, target: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """IoU over the last two axes: (..., H, W) -> (...). Empty-vs-empty gives 1."""
    inter, union = occupancy_counts(pred, target, threshold)
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def ssim(pred: np.ndarray, target: np.ndarray) -> float:
    """SSIM of one (H, W) probability map against the ground truth (data_range 1)."""
    return float(structural_similarity(np.asarray(target, np.float64), np.asarray(pred, np.float64), data_range=1.0))


def nmi(pred: np.ndarray, target: np.ndarray, bins: int = 100) -> float:
    """NMI of one (H, W) map against the ground truth, constant maps handled (module docstring)."""
    a, b = np.asarray(target, np.float64), np.asarray(pred, np.float64)
    ca, cb = np.ptp(a) == 0, np.ptp(b) == 0
    if ca and cb:
        return 2.0 if a.flat[0] == b.flat[0] else 1.0
    return float(normalized_mutual_information(a, b, bins=bins))


def per_step_metrics(pred: np.ndarray, target: np.ndarray, threshold: float = 0.5, bins: int = 100) -> dict[str, np.ndarray]:
    """Metrics of one forecast (tau, H, W) against ground truth (tau, H, W): each (tau,) float64."""
    pred, target = np.asarray(pred), np.asarray(target)
    if pred.shape != target.shape:
        raise ValueError(f"forecast {pred.shape} and ground truth {target.shape} differ")
    return dict(
        iou=iou(pred, target, threshold).astype(np.float64),
        ssim=np.array([ssim(p, g) for p, g in zip(pred, target)]),
        nmi=np.array([nmi(p, g, bins) for p, g in zip(pred, target)]),
    )


@dataclass
class MetricAccumulator:
    """Running per-step sums over a split: ``update(pred, target)`` per window, ``summary()`` at the end."""

    tau: int = 10
    threshold: float = 0.5
    bins: int = 100
    _sum: dict[str, np.ndarray] = field(default_factory=dict)
    _sq: dict[str, np.ndarray] = field(default_factory=dict)
    count: int = 0

    def __post_init__(self) -> None:
        for m in METRICS:
            self._sum[m] = np.zeros(self.tau)
            self._sq[m] = np.zeros(self.tau)

    def update(self, pred: np.ndarray, target: np.ndarray) -> dict[str, np.ndarray]:
        r = per_step_metrics(pred, target, self.threshold, self.bins)
        for m in METRICS:
            self._sum[m] += r[m]
            self._sq[m] += r[m] ** 2
        self.count += 1
        return r

    def summary(self) -> dict[str, dict[str, list[float] | float]]:
        """{metric: {"mean": per-step means, "std": per-step stds, "overall": mean over steps}}."""
        if self.count == 0:
            raise ValueError("no windows accumulated")
        out: dict[str, dict] = {}
        for m in METRICS:
            mean = self._sum[m] / self.count
            var = np.maximum(self._sq[m] / self.count - mean**2, 0.0)
            out[m] = dict(mean=mean.tolist(), std=np.sqrt(var).tolist(), overall=float(mean.mean()))
        return out


# ------------------------------------------------------------------------------------------
# motion-sensitive metrics (beyond the paper's figure): whole-grid IoU/SSIM/NMI are dominated by
# walls and by people standing still, so a forecast that copies o_t scores well on them. These
# score only the cells that become occupied *away from* o_t: a cell is "new" at t+k when it is
# occupied then and farther than ``dilation`` cells (4-neighbourhood steps) from every cell
# occupied in o_t. The dilation (1 by default) keeps the sub-cell jitter of walls under
# ego-motion out of the count: without it, a forecast that only blurs o_t by one cell scores a
# high "new-cell recall" without predicting any motion. ``forte-gym predict-bench`` reports them
# on a dataset (``--data``) and along simulated drives (``--closed-loop``), both through
# :func:`motion_counts` and :func:`motion_scores`.

MOTION_METRICS = ("change_iou", "new_recall", "new_precision")


def _dilate(o: np.ndarray, dilation: int) -> np.ndarray:
    if dilation <= 0:
        return o
    from scipy import ndimage

    structure = np.zeros((3,) * o.ndim, dtype=bool)
    structure[(1,) * (o.ndim - 2)] = ndimage.generate_binary_structure(2, 1)  # per grid, 4-neighbourhood
    return ndimage.binary_dilation(o, structure=structure, iterations=dilation)


def away_from(last: np.ndarray, dilation: int = 1, inclusive: bool = False) -> np.ndarray:
    """The cells farther than ``dilation`` cells (4-neighbourhood steps, per grid) from every
    occupied cell of o_t (``last``, (..., H, W); occupied as :func:`occupied` at 0.5)."""
    return ~_dilate(np.ascontiguousarray(occupied(last, 0.5, inclusive)), dilation)


def motion_counts(
    pred: np.ndarray, target: np.ndarray, last: np.ndarray, threshold: float = 0.5, dilation: int = 1,
    inclusive: bool = False,
) -> np.ndarray:
    """Counts over the last two axes, (..., H, W) -> (5, ...): [moved intersection, moved union,
    new hits, new truth, new forecast], all over the cells outside o_t dilated by ``dilation``.

    ``last`` is o_t in the forecast's frame (broadcastable to ``target``). Summing the counts
    over windows and dividing (:func:`motion_scores`) gives dataset-level ratios: the change
    IoU (IoU of forecast and truth away from o_t), the new-cell recall and the new-cell precision.
    A cell is occupied above ``threshold`` (forecast) or 0.5 (truth and o_t); ``inclusive``
    counts the threshold itself as occupied (:func:`occupied`).
    """
    p = occupied(pred, threshold, inclusive)
    g = occupied(target, 0.5, inclusive)
    away = np.broadcast_to(away_from(last, dilation, inclusive), g.shape)
    new = g & away
    pa = p & away
    ax = (-2, -1)
    return np.stack([
        (pa & new).sum(ax), (pa | new).sum(ax), (pa & new).sum(ax), new.sum(ax), pa.sum(ax),
    ]).astype(np.float64)


def motion_scores(counts: np.ndarray) -> dict[str, np.ndarray]:
    """Ratios of summed :func:`motion_counts` (5, tau): change IoU, new recall, new precision
    (NaN where the denominator is 0: nothing moved, or nothing was forecast away from o_t)."""
    c = np.asarray(counts, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "change_iou": np.where(c[1] > 0, c[0] / c[1], np.nan),
            "new_recall": np.where(c[3] > 0, c[2] / c[3], np.nan),
            "new_precision": np.where(c[4] > 0, c[2] / c[4], np.nan),
        }
