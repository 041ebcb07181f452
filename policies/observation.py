"""The observation keys a navigation policy reads, checked before it plans on them."""
from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

__all__ = ["FINITE_KEYS", "check_finite"]

# keys that must be finite: the odometry pose, the measured velocity and the goal. The scan may
# hold NaN, inf or 0 beams (no return, a dropped beam): the policies read those as no hit
FINITE_KEYS = ("pose", "velocity", "goal")


def check_finite(observation: Mapping[str, np.ndarray], keys: Iterable[str] = FINITE_KEYS) -> None:
    """``ValueError`` naming the first of ``keys`` in ``observation`` (single or batched) that
    holds a NaN or an infinite value, and the offending row of a batch."""
    for k in keys:
        if k not in observation:
            continue
        a = np.asarray(observation[k])
        if a.dtype.kind not in "fc" or np.isfinite(a).all():
            continue
        if a.ndim > 1:  # a batch: name the first bad index
            i = int(np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1))[0])
            raise ValueError(f"observation[{k!r}][{i}] must be finite, got {a[i]}")
        raise ValueError(f"observation[{k!r}] must be finite, got {a}")
