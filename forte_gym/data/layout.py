"""The OGM-Turtlebot2 dataset layout (Xie et al., SOGMP), written and read by the same code.

The published layout, as TempleRAIL's reader (``VaeTestDataset`` in SOGMP / SCOPE
``scripts/model.py``) opens it: one list file per modality, inside that modality's folder::

    ROOT/
      meta.json                          (ours only: collection config, counts, the sensor)
      train/ scans/train.txt             file names, one per line, in time order
             scans/NNNNNNN.npy           (n_beams,) float ranges in m (1080 by default)
             positions/train.txt
             positions/NNNNNNN.npy       (3,) odometry pose (x, y, yaw)
             velocities/train.txt
             velocities/NNNNNNN.npy      (2,) measured (v, omega)
             episodes.csv                (ours only) episode boundaries, see below
      val/ ...   test/ ...

Frame k of a split is line k of each of its three list files (names relative to that
modality's folder; lines without ``.npy`` are skipped, surrounding whitespace dropped); the
three lists must be equally long. Frames are 10 Hz. A dataset written by this project before
it followed that layout (one list ``ROOT/<split>/<split>.txt`` or ``ROOT/<split>.txt`` naming
the files of all three folders) is still read. The published dataset has no episode file;
ours has ``episodes.csv`` with columns ``episode,start,length,scenario,seed,variant``, where
``start`` indexes the list order and episodes may not overlap. Every scan must hold the
sensor's beam count: the sensor ``meta.json`` declares under ``"sensor"`` (the
:class:`~forte_gym.spec.SensorSpec` fields, written by :class:`DatasetWriter`), else the
default ``SensorSpec`` (1080 beams over 270 deg, as the published dataset). Cleaning (the
published reader's rule, applied on read, in float64 before the cast to float32): NaN, inf
and exactly-30 scan values (the raw no-return value) become the sensor's no-return range
(20.0); NaN/inf in positions and velocities become 0. Every format error is a
:class:`DatasetFormatError` naming the file.
"""
from __future__ import annotations

import csv
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forte_gym.config import ConfigError
from forte_gym.spec import DEFAULT_SENSOR, SensorSpec, coerce_spec

SPLITS = ("train", "val", "test")
NAME_DIGITS = 7
EPISODE_FIELDS = ("episode", "start", "length", "scenario", "seed", "variant")


class DatasetFormatError(FileNotFoundError):
    """A dataset file is missing or malformed; the message names the file."""


RAW_NO_RETURN = 30.0  # the published dataset's raw no-return range value (m)


def clean_scans(scans: np.ndarray, no_return: float = 20.0, compute_dtype: type = np.float32) -> np.ndarray:
    """The published cleaning rule: NaN, inf and exactly 30.0 become ``no_return``; compared in
    ``compute_dtype`` (float64: as the published reader, which cleans before its float32 cast),
    returned as float32."""
    s = np.array(scans, dtype=compute_dtype, copy=True)
    s[~np.isfinite(s) | (s == RAW_NO_RETURN)] = no_return
    return s.astype(np.float32)


def clean_states(x: np.ndarray) -> np.ndarray:
    """NaN / inf in positions or velocities become 0 (float64)."""
    x = np.array(x, dtype=np.float64, copy=True)
    x[~np.isfinite(x)] = 0.0
    return x


@dataclass
class SplitData:
    """One split in memory, in list-file (time) order.

    scans (N, n_beams) float32 cleaned ranges in m; positions (N, 3) float64;
    velocities (N, 2) float64; names (N,) scan file names; episodes (E, 2) int64 (start, length),
    one episode covering everything when the dataset has no boundary file;
    episode_info: the boundary-file rows (empty without one); sensor: the LiDAR the scans
    were checked against (declared in ``meta.json``, else the default).
    """

    scans: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    names: list[str]
    episodes: np.ndarray
    episode_info: list[dict[str, str]] = field(default_factory=list)
    sensor: SensorSpec = DEFAULT_SENSOR
    lists: dict[str, list[str]] = field(default_factory=dict)  # file names per modality (names = lists["scans"])

    @property
    def has_boundaries(self) -> bool:
        return bool(self.episode_info)


MODALITIES = ("scans", "positions", "velocities")


def list_files(root: str | os.PathLike, split: str) -> dict[str, Path]:
    """The split's list file per modality: ``ROOT/split/<modality>/split.txt`` (the published
    layout), else one legacy list (``ROOT/split/split.txt``, then ``ROOT/split.txt``) for all three;
    neither is a :class:`DatasetFormatError` naming the expected layout."""
    root = Path(root)
    published = {m: root / split / m / f"{split}.txt" for m in MODALITIES}
    present = [m for m, p in published.items() if p.is_file()]
    if len(present) == len(MODALITIES):
        return published
    if present:
        missing = [str(published[m]) for m in MODALITIES if m not in present]
        raise DatasetFormatError(f"split {split!r} has {', '.join(str(published[m]) for m in present)} but not "
                                 f"{', '.join(missing)}: the published layout keeps one list file per modality")
    for p in (root / split / f"{split}.txt", root / f"{split}.txt"):
        if p.is_file():
            return {m: p for m in MODALITIES}
    raise DatasetFormatError(
        f"no list file for split {split!r}: expected the published layout {root / split}/{{scans,positions,velocities}}/"
        f"{split}.txt (one list per modality, as TempleRAIL's reader opens it)"
    )


def list_file(root: str | os.PathLike, split: str) -> Path:
    """The split's scan list file (``ROOT/split/scans/split.txt``, or the legacy single list)."""
    return list_files(root, split)["scans"]


def _names_in(path: Path) -> list[str]:
    return [ln.strip() for ln in path.read_text().splitlines() if ln.strip().endswith(".npy")]


def read_lists(root: str | os.PathLike, split: str) -> dict[str, list[str]]:
    """File names listed per modality (relative to ``ROOT/split/<modality>/``), in order; the
    three lists must be equally long (a :class:`DatasetFormatError` naming them otherwise)."""
    files = list_files(root, split)
    lists = {m: _names_in(p) for m, p in files.items()}
    lengths = {m: len(v) for m, v in lists.items()}
    if len(set(lengths.values())) > 1:
        raise DatasetFormatError("the list files of split " + repr(split) + " differ in length: "
                                 + ", ".join(f"{files[m]} {n}" for m, n in lengths.items()))
    return lists


def read_names(root: str | os.PathLike, split: str) -> list[str]:
    """File names the scan list of a split names: the lines ending in '.npy', in order, one name
    per line (a name may hold spaces; surrounding whitespace is dropped)."""
    return read_lists(root, split)["scans"]


def declared_sensor(root: str | os.PathLike) -> SensorSpec:
    """The sensor ``ROOT/meta.json`` declares under ``"sensor"``, else the default SensorSpec."""
    path = Path(root) / "meta.json"
    if not path.is_file():
        return DEFAULT_SENSOR
    try:
        meta = json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise DatasetFormatError(f"{path}: unreadable dataset metadata ({exc})") from exc
    if not isinstance(meta, dict) or "sensor" not in meta:
        return DEFAULT_SENSOR
    try:
        return coerce_spec(SensorSpec, meta["sensor"], f"{path}: sensor")
    except ConfigError as exc:
        raise DatasetFormatError(f"{path}: invalid sensor declaration ({exc})") from exc


def _episode_rows(path: Path) -> tuple[np.ndarray, list[dict[str, str]]]:
    """(start, length) pairs (E, 2) int64 and the raw rows of an episode file."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        ep = np.array([[int(r["start"]), int(r["length"])] for r in rows], dtype=np.int64).reshape(-1, 2)
    except (KeyError, ValueError, TypeError) as exc:
        raise DatasetFormatError(f"{path}: malformed episode file ({type(exc).__name__}: {exc})") from exc
    return ep, rows


def check_episodes(ep: np.ndarray, n: int, path: Path) -> None:
    """Episodes (E, 2) (start, length) must have length >= 1, lie within the n listed frames
    and not overlap (in any order); else a DatasetFormatError naming ``path`` and the rows."""
    for row, (s, length) in enumerate(ep):
        if length < 1 or s < 0 or s + length > n:
            raise DatasetFormatError(f"{path}: episode row {row} (start {s}, length {length}) does not lie "
                                     f"within the {n} listed frames")
    order = np.argsort(ep[:, 0], kind="stable")
    for a, b in zip(order[:-1], order[1:]):
        if ep[a, 0] + ep[a, 1] > ep[b, 0]:
            raise DatasetFormatError(f"{path}: episode rows {a} (frames {ep[a, 0]}..{ep[a, 0] + ep[a, 1] - 1}) "
                                     f"and {b} (from frame {ep[b, 0]}) overlap")


def read_episodes(root: str | os.PathLike, split: str, n: int) -> tuple[np.ndarray, list[dict[str, str]]]:
    """Episode (start, length) pairs from ``episodes.csv`` (checked), or one episode of all n frames."""
    path = Path(root) / split / "episodes.csv"
    if not path.is_file():
        return np.array([[0, n]], dtype=np.int64), []
    ep, rows = _episode_rows(path)
    check_episodes(ep, n, path)
    return ep, rows


def load_values(path: Path, n_values: int, what: str) -> np.ndarray:
    """The ``n_values`` numbers of one dataset file (flattened), or a DatasetFormatError naming
    ``path``: missing, unreadable (or pickled), not numeric, or another count (``what`` says
    which count was expected, e.g. "the sensor's 1080 beams")."""
    if not path.is_file():
        raise DatasetFormatError(f"missing dataset file: {path}")
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise DatasetFormatError(f"unreadable dataset file: {path} ({exc})") from exc
    a = np.asarray(a)
    if a.dtype.kind not in "biuf":
        raise DatasetFormatError(f"{path}: expected numbers, found dtype {a.dtype}")
    a = a.reshape(-1)
    if a.size != n_values:
        raise DatasetFormatError(f"{path}: expected {n_values} values ({what}), found {a.size}")
    return a


def read_split(root: str | os.PathLike, split: str, progress: bool = False,
               sensor: SensorSpec | None = None) -> SplitData:
    """Load, check and clean one split (real OGM-Turtlebot2 or ours). Every scan must hold
    ``sensor.n_beams`` values (default: :func:`declared_sensor`); errors name the file."""
    root = Path(root)
    sensor = declared_sensor(root) if sensor is None else sensor
    lists = read_lists(root, split)
    names = lists["scans"]
    if not names:
        raise DatasetFormatError(f"{list_file(root, split)} lists no .npy files")
    n = len(names)
    d = root / split
    beams = f"the sensor's {sensor.n_beams} beams"
    scans = np.empty((n, sensor.n_beams), dtype=np.float32)
    pos = np.empty((n, 3), dtype=np.float64)
    vel = np.empty((n, 2), dtype=np.float64)
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"read {split}", unit="frame", leave=False)
    for i in it:
        scans[i] = clean_scans(load_values(d / "scans" / names[i], sensor.n_beams, beams), sensor.max_range,
                               np.float64)
        pos[i] = load_values(d / "positions" / lists["positions"][i], 3, "a pose x, y, yaw")
        vel[i] = load_values(d / "velocities" / lists["velocities"][i], 2, "a velocity v, omega")
    episodes, info = read_episodes(root, split, n)
    return SplitData(scans, clean_states(pos), clean_states(vel), names, episodes, info, sensor, lists)


class DatasetWriter:
    """Writes episodes into the published OGM-Turtlebot2 layout (``<split>/<modality>/<split>.txt``
    lists beside the ``.npy`` files; plus ``episodes.csv`` and ``meta.json``).

    ``sensor`` is the LiDAR that took the scans: every scan must hold ``sensor.n_beams``
    values, and ``meta.json`` declares it (``"sensor"``) for the reader to check against.

    >>> w = DatasetWriter("data/mine"); w.add_episode("train", scans, poses, vels, scenario="corridor", seed=3)
    >>> w.close(meta={...})
    """

    def __init__(self, root: str | os.PathLike, overwrite: bool = False, sensor: SensorSpec = DEFAULT_SENSOR) -> None:
        self.root = Path(root)
        self.sensor = sensor
        if self.root.exists() and any(self.root.iterdir()) and not overwrite:
            raise FileExistsError(f"{self.root} exists and is not empty (pass overwrite=True)")
        self._names: dict[str, list[str]] = {s: [] for s in SPLITS}
        self._episodes: dict[str, list[dict[str, Any]]] = {s: [] for s in SPLITS}
        for s in SPLITS:
            for sub in MODALITIES:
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
        if scans.ndim != 2 or scans.shape[1] != self.sensor.n_beams:
            raise ValueError(f"scans have shape {scans.shape}, the sensor {self.sensor.n_beams} beams per scan")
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
            listing = "".join(n + "\n" for n in self._names[s])
            for m in MODALITIES:  # the published layout: one list per modality folder
                (self.root / s / m / f"{s}.txt").write_text(listing)
            with open(self.root / s / "episodes.csv", "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EPISODE_FIELDS)
                w.writeheader()
                w.writerows(self._episodes[s])
        info = dict(meta or {})
        info["sensor"] = asdict(self.sensor)
        info["frames"] = self.counts()
        info["episodes"] = {s: len(v) for s, v in self._episodes.items()}
        (self.root / "meta.json").write_text(json.dumps(info, indent=2, default=str))
