"""How many CPU threads torch uses, chosen per operation (ground floor, like geometry.py).

torch's intra-op pool defaults to one thread per core, and its OpenMP workers spin-wait
after every parallel region. On a small machine shared with other busy processes a small
operation split over two threads then waits for a descheduled worker: the FORTE grid
transform (10 x 64 x 64 bilinear samples) took 0.2 s instead of 1 ms from a plain script on a
busy 2-core machine. So the library picks the thread count of each torch operation on
purpose instead of inheriting the global one:

- ``mapping.transform.transform_grids`` always runs on ``TRANSFORM_THREADS`` = 1 thread;
- ``LDMPredictor`` runs its network on ``LDMPredictor(threads=n)`` threads, by default on
  :func:`predictor_threads`: 1 (``PREDICTOR_THREADS``; measured on a busy 2-core machine
  without the CLI's spin setting: 123 ms per N_s = 8 forecast on 1 thread, 481 ms on 2)
  unless the program chose a count with :func:`set_torch_threads`.

The knob: ``forte_gym.threads.set_torch_threads(n)`` sets torch's global count
(``torch.set_num_threads``) and lets the predictors use n threads too (the CLI's
``--threads`` / ``--torch-threads`` options call it). The CLI also sets ``GOMP_SPINCOUNT``
(a shorter OpenMP spin-wait) before torch is imported; a script can export it in the shell.
:func:`torch_threads` is the context manager the library uses for the per-operation choice.
"""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

TRANSFORM_THREADS = 1  # grid transform: too small to gain from a second thread
PREDICTOR_THREADS = 1  # predictor networks, unless set_torch_threads chose another count

_chosen: int | None = None  # the count set_torch_threads was given, if it was called


def set_torch_threads(n: int) -> None:
    """Use ``n`` torch CPU threads: torch's global intra-op count and the predictors' count."""
    global _chosen
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"set_torch_threads needs a positive int, got {n!r}")
    torch.set_num_threads(n)
    _chosen = n


def predictor_threads() -> int:
    """Threads a predictor network runs on: the count given to :func:`set_torch_threads`,
    else ``PREDICTOR_THREADS`` (1)."""
    return PREDICTOR_THREADS if _chosen is None else _chosen


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads, restoring the previous count after
    (``None``: leave torch's setting as it is). Switching costs well under a microsecond."""
    if n is None:
        yield
        return
    if int(n) < 1:
        raise ValueError(f"torch_threads needs n >= 1 or None, got {n!r}")
    before = torch.get_num_threads()
    if before == n:
        yield
        return
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def cpu_bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 convolutions natively (oneDNN's AVX512-BF16 / AMX check).
    Without it torch emulates bf16, tens of times slower than float32 (seen on a 2-core AMD
    EPYC: a SCOPE forecast in minutes instead of seconds)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # a torch without the oneDNN check
        return False


def warn_if_bf16_emulated(what: str) -> None:
    """Warn that ``what`` runs in bfloat16 on a CPU that emulates it (see cpu_bf16_supported)."""
    if not cpu_bf16_supported():
        import warnings

        warnings.warn(f"{what} runs in bfloat16, which this CPU emulates (no AVX512-BF16 / AMX): expect it "
                      f"tens of times slower than float32; use float32 here", stacklevel=3)
