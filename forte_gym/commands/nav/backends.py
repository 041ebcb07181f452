"""Where episodes run: in this process, in a process pool, or as Ray tasks.

Every backend maps :func:`~.episode.run_episode` over the tasks and yields the
:class:`~.episode.EpisodeResult` s as they finish (in completion order); the results are the
same whichever backend ran them (see :mod:`.episode`).

* ``local``: ``workers`` = 1 runs in this process; more use a ``spawn`` process pool.
* ``ray``: one Ray task per episode (``num_cpus=1`` each). Without an address, a local Ray
  instance with ``workers`` CPUs is started (and shut down after); with ``address`` (e.g.
  ``ray://head:10001`` or ``auto``) the episodes fan out over that cluster, whose nodes must
  have forte-gym (the same version) and its dependencies installed. Needs the ``ray`` extra
  (``pip install "forte-gym[ray]"``).
"""
from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterable, Iterator
from typing import Any

from forte_gym.commands.nav.episode import EpisodeResult, EpisodeTask, run_episode

BACKENDS = ("local", "ray")

__all__ = ["BACKENDS", "LocalBackend", "RayBackend", "make_backend"]


class LocalBackend:
    """Episodes in this process (``workers`` = 1) or a spawn pool of ``workers`` processes."""

    def __init__(self, workers: int = 1) -> None:
        self.parallelism = max(1, int(workers))

    def __enter__(self) -> LocalBackend:
        return self

    def __exit__(self, *exc: Any) -> None:
        return None

    def run(self, tasks: Iterable[EpisodeTask]) -> Iterator[EpisodeResult]:
        tasks = list(tasks)
        if self.parallelism == 1 or len(tasks) <= 1:
            yield from map(run_episode, tasks)
            return
        with mp.get_context("spawn").Pool(min(self.parallelism, len(tasks))) as pool:
            yield from pool.imap_unordered(run_episode, tasks)


class RayBackend:
    """Episodes as Ray tasks on a local instance (``address`` None) or a cluster."""

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        try:
            import ray
        except ImportError as exc:
            raise SystemExit('--backend ray needs Ray: pip install "forte-gym[ray]" (or pip install ray)') from exc
        self._ray = ray
        self.address = address
        self.workers = max(1, int(workers))
        self.parallelism = self.workers
        self._started = False

    def __enter__(self) -> RayBackend:
        ray = self._ray
        if not ray.is_initialized():
            if self.address is None:
                ray.init(num_cpus=self.workers, include_dashboard=False)
            else:
                ray.init(address=self.address)
            self._started = True
        self.parallelism = max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._started:
            self._ray.shutdown()

    def run(self, tasks: Iterable[EpisodeTask]) -> Iterator[EpisodeResult]:
        ray = self._ray
        remote = ray.remote(num_cpus=1)(run_episode)
        pending = [remote.remote(t) for t in tasks]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            for ref in pending:  # interrupted: do not leave episodes running on the cluster
                ray.cancel(ref)


def make_backend(name: str, workers: int, address: str | None = None) -> LocalBackend | RayBackend:
    """The backend called ``name`` (one of ``BACKENDS``)."""
    if name == "ray":
        return RayBackend(workers, address)
    if address is not None:
        raise SystemExit("--ray-address needs --backend ray")
    return LocalBackend(workers)
