"""Prediction metrics (IoU, SSIM, NMI per future step) and navigation metrics."""
from forte_gym.metrics.prediction import (
    METRICS,
    MetricAccumulator,
    iou,
    nmi,
    per_step_metrics,
    ssim,
)

__all__ = ["METRICS", "MetricAccumulator", "iou", "nmi", "per_step_metrics", "ssim"]
