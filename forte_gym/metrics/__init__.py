"""Prediction metrics (IoU, SSIM, NMI per future step) and navigation metrics."""
from forte_gym.metrics.navigation import (
    PERSONAL_SPACE_RADIUS,
    count_entries,
    path_length,
    pedestrian_distances,
    stage_time_stats,
    static_distances,
    time_inside,
    wilson_interval,
)
from forte_gym.metrics.prediction import (
    METRICS,
    MetricAccumulator,
    iou,
    nmi,
    per_step_metrics,
    ssim,
)

__all__ = ["METRICS", "MetricAccumulator", "iou", "nmi", "per_step_metrics", "ssim",
           "PERSONAL_SPACE_RADIUS", "count_entries", "path_length", "pedestrian_distances",
           "stage_time_stats", "static_distances", "time_inside", "wilson_interval"]
