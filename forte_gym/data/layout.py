"""The OGM-Turtlebot2 dataset layout (Xie et al., SOGMP), written and read by the same code.

::

    ROOT/
      meta.json                       (ours only: collection config, counts)
      train/ train.txt                list of file names, one per line, in time order
             scans/NNNNNNN.npy        (1080,) float ranges in m
             positions/NNNNNNN.npy    (3,) odometry pose (x, y, yaw)
             velocities/NNNNNNN.npy   (2,) measured (v, omega)
             episodes.csv             (ours only) episode boundaries, see below
      val/ ...   test/ ...

Frames are 10 Hz. The list file is looked up at ``ROOT/<split>/<split>.txt`` (where the
published dataset keeps it) and then at ``ROOT/<split>.txt``. The published dataset has no
episode file; ours has ``episodes.csv`` with columns
``episode,start,length,scenario,seed,variant``, where ``start`` indexes the list file order.
Cleaning (the published dataset's rule, applied on read): NaN, inf and exactly-30 scan
values become 20.0; NaN/inf in positions and velocities become 0.
"""
from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SPLITS = ("train", "val", "test")
N_BEAMS = 1080
NAME_DIGITS = 7
EPISODE_FIELDS = ("episode", "start", "length", "scenario", "seed", "variant")


class DatasetFormatError(FileNotFoundError):
    """A dataset file is missing or malformed; the message names the file."""


def clean_scans(scans: np.ndarray, no_return: float = 20.0) -> np.ndarray:
    """The published cleaning rule: NaN, inf and exactly 30.0 become ``no_return`` (float32)."""
    s = np.array(scans, dtype=np.float32, copy=True)
    s[~np.isfinite(s) | (s == 30.0)] = no_return
    return s


def clean_states(x: np.ndarray) -> np.ndarray:
    """NaN / inf in positions or velocities become 0 (float64)."""
    x = np.array(x, dtype=np.float64, copy=True)
    x[~np.isfinite(x)] = 0.0
    return x


@dataclass
class SplitData:
    """One split in memory, in list-file (time) order.

    scans (N, n_beams) float32 cleaned ranges in m; positions (N, 3) float64;
    velocities (N, 2) float64; names (N,) file names; episodes (E, 2) int64 (start, length),
    one episode covering everything when the dataset has no boundary file;
    episode_info: the boundary-file rows (empty without one).
    """

    scans: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    names: list[str]
    episodes: np.ndarray
    episode_info: list[dict[str, str]] = field(default_factory=list)

    @property
    def has_boundaries(self) -> bool:
        return bool(self.episode_info)


def list_file(root: str | os.PathLike, split: str) -> Path:
    """Path of the split's list file (``ROOT/split/split.txt``, else ``ROOT/split.txt``)."""
    root = Path(root)
    for p in (root / split / f"{split}.txt", root / f"{split}.txt"):
        if p.is_file():
            return p
    raise DatasetFormatError(
        f"no list file for split {split!r}: neither {root / split / (split + '.txt')} "
        f"nor {root / (split + '.txt')} exists"
    )


def read_names(root: str | os.PathLike, split: str) -> list[str]:
    """File names listed for a split (lines holding '.npy', in order)."""
    lines = list_file(root, split).read_text().split()
    return [ln.strip() for ln in lines if ln.strip().endswith(".npy")]


def read_episodes(root: str | os.PathLike, split: str, n: int) -> tuple[np.ndarray, list[dict[str, str]]]:
    """Episode (start, length) pairs from ``episodes.csv``, or one episode of all n frames."""
    path = Path(root) / split / "episodes.csv"
    if not path.is_file():
        return np.array([[0, n]], dtype=np.int64), []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        ep = np.array([[int(r["start"]), int(r["length"])] for r in rows], dtype=np.int64).reshape(-1, 2)
    except (KeyError, ValueError) as exc:
        raise DatasetFormatError(f"{path}: malformed episode file ({exc})") from exc
    if len(ep) and (ep[:, 0].min() < 0 or (ep[:, 0] + ep[:, 1]).max() > n):
        raise DatasetFormatError(f"{path}: episodes reach beyond the {n} listed frames")
    return ep, rows


def _load(path: Path, shape_tail: tuple[int, ...] | None) -> np.ndarray:
    if not path.is_file():
        raise DatasetFormatError(f"missing dataset file: {path}")
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise DatasetFormatError(f"unreadable dataset file: {path} ({exc})") from exc
    a = np.asarray(a).reshape(-1)
    if shape_tail is not None and a.size != int(np.prod(shape_tail)):
        raise DatasetFormatError(f"{path}: expected {int(np.prod(shape_tail))} values, found {a.size}")
    return a


def read_split(root: str | os.PathLike, split: str, progress: bool = False) -> SplitData:
    """Load and clean one split (real OGM-Turtlebot2 or ours). Errors name the missing file."""
    root = Path(root)
    names = read_names(root, split)
    if not names:
        raise DatasetFormatError(f"{list_file(root, split)} lists no .npy files")
    n = len(names)
    d = root / split
    first = _load(d / "scans" / names[0], None)
    scans = np.empty((n, first.size), dtype=np.float32)
    pos = np.empty((n, 3), dtype=np.float64)
    vel = np.empty((n, 2), dtype=np.float64)
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"read {split}", unit="frame", leave=False)
    for i in it:
        scans[i] = _load(d / "scans" / names[i], (first.size,))
        pos[i] = _load(d / "positions" / names[i], (3,))
        vel[i] = _load(d / "velocities" / names[i], (2,))
    episodes, info = read_episodes(root, split, n)
    return SplitData(clean_scans(scans), clean_states(pos), clean_states(vel), names, episodes, info)


class DatasetWriter:
    """Writes episodes into the OGM-Turtlebot2 layout (plus ``episodes.csv`` and ``meta.json``).

    >>> w = DatasetWriter("data/mine"); w.add_episode("train", scans, poses, vels, scenario="corridor", seed=3)
    >>> w.close(meta={...})
    """

    def __init__(self, root: str | os.PathLike, overwrite: bool = False) -> None:
        self.root = Path(root)
        if self.root.exists() and any(self.root.iterdir()) and not overwrite:
            raise FileExistsError(f"{self.root} exists and is not empty (pass overwrite=True)")
        self._names: dict[str, list[str]] = {s: [] for s in SPLITS}
        self._episodes: dict[str, list[dict[str, Any]]] = {s: [] for s in SPLITS}
        for s in SPLITS:
            for sub in ("scans", "positions", "velocities"):
                (self.root / s / sub).mkdir(parents=True, exist_ok=True)

    def add_episode(
        self,
        split: str,
        scans: np.ndarray,
        positions: np.ndarray,
        velocities: np.ndarray,
        scenario: str = "",
        seed: int = -1,
        variant: str = "",
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        scans = np.asarray(scans, dtype=np.float32)
        positions = np.asarray(positions, dtype=np.float64)
        velocities = np.asarray(velocities, dtype=np.float64)
        if not (len(scans) == len(positions) == len(velocities)):
            raise ValueError("scans, positions and velocities differ in length")
        names = self._names[split]
        start = len(names)
        d = self.root / split
        for k in range(len(scans)):
            name = f"{start + k:0{NAME_DIGITS}d}.npy"
            np.save(d / "scans" / name, scans[k])
            np.save(d / "positions" / name, positions[k])
            np.save(d / "velocities" / name, velocities[k])
            names.append(name)
        self._episodes[split].append(
            dict(episode=len(self._episodes[split]), start=start, length=len(scans),
                 scenario=scenario, seed=seed, variant=variant)
        )

    def counts(self) -> dict[str, int]:
        return {s: len(v) for s, v in self._names.items()}

    def close(self, meta: dict[str, Any] | None = None) -> None:
        for s in SPLITS:
            (self.root / s / f"{s}.txt").write_text("".join(n + "\n" for n in self._names[s]))
            with open(self.root / s / "episodes.csv", "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
                w.writeheader()
                w.writerows(self._episodes[s])
        info = dict(meta or {})
        info["frames"] = self.counts()
        info["episodes"] = {s: len(v) for s, v in self._episodes.items()}
        (self.root / "meta.json").write_text(json.dumps(info, indent=2, default=str))
