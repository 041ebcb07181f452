"""Windows of 10 past + 10 future frames from an OGM-Turtlebot2-layout dataset, as a torch Dataset.

``OGMWindowDataset(root, split, mode="forte")`` serves, for every window start s (frames
s .. s+19, never straddling an episode boundary where boundaries are known; t = s + 9 is
the "current" frame), a dict of float32 tensors. (TempleRAIL's reader instead serves one
window per listed frame idx, starting at idx, or at idx - 20 for the last 20 frames, whatever
the episodes: ``docs/baselines_scope.md``.)

=================  ==================  ===================================================
key                shape               meaning
=================  ==================  ===================================================
past_ogm           (10, 64, 64)        past scans t-9..t aligned to F^_{t+1} (binary)
static_map         (64, 64)            Bayesian static-map probabilities m_t in F^_{t+1}
static_binary      (64, 64)            m_t > StaticMapParams.threshold
future_ogm         (10, 64, 64)        ground truth: scans t+1..t+10 placed with their TRUE
                                       poses, expressed in F^_{t+1} (binary)
frame              (3,)                world/odometry pose of F^_{t+1}
poses              (20, 3)             raw odometry poses of the 20 frames
velocities         (20, 2)             raw (v, omega)
scans              (20, 1080)          cleaned raw ranges
=================  ==================  ===================================================

``mode="scope"`` adds the SCOPE-style view (computed on the fly, about 1 ms a window):
``frames`` (10, 3) the constant-velocity frames F^_{t+k}, ``past_ogm_scope``
(10, 10, 64, 64) the past scans aligned to each F^_{t+k}, and ``future_ogm_scope``
(10, 64, 64) step k of the ground truth in its own frame F^_{t+k}. The FORTE keys stay
as they are (``static_map`` in F^_{t+1}; ``forte_gym.mapping.transform_grids`` moves it
into any F^_{t+k}).

The model inputs of a window are those of inference: its past half becomes a
:class:`~forte_gym.mapping.history.History` (with the dataset's sensor) and goes through
``prepare_forte_inputs`` / ``prepare_scope_inputs`` (``forte_gym.mapping.pipeline``), the
functions the predictors call at run time; only the ground truth is computed here.

Speed: on first use, each split is packed into ``<root>/<split>/.forte_cache/<key>/``
(or ``cache_dir``): the cleaned raw arrays plus per-window bit-packed OGMs and the static
map quantized to uint8 (error <= 1/510 in probability), all memory-mapped. The key hashes
the list file, the episode file, ``meta.json``, the size and modification time of every
listed ``.npy`` and every parameter, so a changed dataset (a file edited in place included)
or parameter builds a new cache; ``rebuild=True`` forces it. Old caches are never deleted
automatically: remove the ``.forte_cache`` folder to reclaim the space.

Fastest loading: ``DataLoader(ds, batch_size=64, shuffle=True, collate_fn=collate_windows)``
(the Dataset fetches whole batches through ``__getitems__``); ``ds.get_batch(indices)``
does the same without a DataLoader. Torch's intra-op threads do not help here: on a
shared 2-core machine ``torch.set_num_threads(1)`` in the loading process is faster.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from forte_gym.geometry import se2_relative, transform_points
from forte_gym.mapping.alignment import align_scans
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.ogm import points_to_ogm, scan_to_points
from forte_gym.mapping.pipeline import prepare_forte_inputs, prepare_scope_inputs
from forte_gym.mapping.static_map import DEFAULT_STATIC_MAP, StaticMapParams
from forte_gym.spec import CONTROL_DT, DEFAULT_SENSOR, SensorSpec

from .layout import MODALITIES, declared_sensor, list_files, read_lists, read_split

CACHE_VERSION = 1
MODES = ("forte", "scope")


def window_starts(episodes: np.ndarray, length: int, stride: int = 1) -> np.ndarray:
    """Start indices of all windows of ``length`` frames inside episodes (E, 2) (start, len)."""
    out = [np.arange(s, s + n - length + 1, stride) for s, n in np.asarray(episodes) if n >= length]
    return np.concatenate(out).astype(np.int64) if out else np.zeros(0, dtype=np.int64)


def split_on_pose_jumps(episodes: np.ndarray, positions: np.ndarray, max_jump: float) -> np.ndarray:
    """Cut episodes where consecutive positions are more than ``max_jump`` m apart."""
    out = []
    step = np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1)
    for s, n in episodes:
        cuts = s + 1 + np.flatnonzero(step[s : s + n - 1] > max_jump)
        bounds = np.concatenate([[s], cuts, [s + n]])
        out += [[a, b - a] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def window_history(scans: np.ndarray, poses: np.ndarray, vels: np.ndarray, tau: int = 10,
                   dt: float = CONTROL_DT, sensor: SensorSpec = DEFAULT_SENSOR) -> History:
    """The past half (the first ``tau`` frames) of a window as the History a predictor sees:
    scans (tau, n_beams) ranges in m, float64 odometry poses (x, y, yaw) and (v, omega)."""
    return History(scans=np.asarray(scans[:tau]), poses=np.asarray(poses[:tau], dtype=np.float64),
                   velocities=np.asarray(vels[:tau], dtype=np.float64), dt=dt, sensor=sensor)


def forte_window(
    scans: np.ndarray,
    poses: np.ndarray,
    vels: np.ndarray,
    tau: int = 10,
    dt: float = CONTROL_DT,
    grid: GridSpec = DEFAULT_GRID,
    params: StaticMapParams = DEFAULT_STATIC_MAP,
    sensor: SensorSpec = DEFAULT_SENSOR,
) -> dict[str, np.ndarray]:
    """FORTE view of one window of 2 tau frames (oldest first): the inference inputs of its
    past half (``prepare_forte_inputs``: frame F^_{t+1}, past OGMs, static map) and the ground
    truth, the future scans placed with their TRUE poses in F^_{t+1} (binary)."""
    inputs = prepare_forte_inputs(window_history(scans, poses, vels, tau, dt, sensor), grid, params)
    future = align_scans(scans[tau:], poses[tau:], inputs.frame, grid, sensor.angles, sensor.max_range)
    return dict(frame=inputs.frame, past_ogm=inputs.past_ogm, future_ogm=future, static_prob=inputs.static_prob,
                static_binary=inputs.static_binary)


def scope_window(
    scans: np.ndarray, poses: np.ndarray, vels: np.ndarray, tau: int = 10, dt: float = CONTROL_DT,
    grid: GridSpec = DEFAULT_GRID, sensor: SensorSpec = DEFAULT_SENSOR,
) -> dict[str, np.ndarray]:
    """SCOPE view of one window: the inference inputs of its past half (``prepare_scope_inputs``:
    frames F^_{t+k}, past aligned to each) and the ground truth, future step k in F^_{t+k}."""
    past, frames = prepare_scope_inputs(window_history(scans, poses, vels, tau, dt, sensor), tau, grid)
    rel = se2_relative(frames, np.asarray(poses[tau:], dtype=np.float64))
    fut = points_to_ogm(transform_points(rel, scan_to_points(scans[tau:], sensor.angles, sensor.max_range)), grid)
    return dict(frames=frames, past_ogm_scope=past, future_ogm_scope=fut)


def _build_chunk(args: tuple) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Worker: per-window cached arrays for windows [lo, hi)."""
    cache, lo, hi, tau, dt, grid_d, params_d, sensor_d = args
    grid, params, sensor = GridSpec(**grid_d), StaticMapParams(**params_d), SensorSpec(**sensor_d)
    scans = np.load(os.path.join(cache, "scans.npy"), mmap_mode="r")
    pos = np.load(os.path.join(cache, "positions.npy"), mmap_mode="r")
    vel = np.load(os.path.join(cache, "velocities.npy"), mmap_mode="r")
    starts = np.load(os.path.join(cache, "starts.npy"))
    n = hi - lo
    nb = tau * grid.size * grid.size // 8
    frames = np.empty((n, 3))
    past = np.empty((n, nb), np.uint8)
    fut = np.empty((n, nb), np.uint8)
    stat = np.empty((n, grid.size * grid.size), np.uint8)
    for k, s in enumerate(starts[lo:hi]):
        w = forte_window(scans[s : s + 2 * tau], pos[s : s + 2 * tau], vel[s : s + 2 * tau], tau, dt, grid, params,
                         sensor)
        frames[k] = w["frame"]
        past[k] = np.packbits(w["past_ogm"].astype(np.uint8))
        fut[k] = np.packbits(w["future_ogm"].astype(np.uint8))
        stat[k] = np.rint(w["static_prob"].reshape(-1) * 255.0).astype(np.uint8)
    return lo, frames, past, fut, stat


def input_files_signature(root: str | os.PathLike, split: str) -> bytes:
    """(size in bytes, modification time in ns) of every listed scan/position/velocity file of a
    split, packed as int64 (-1, -1 for a missing file, which the reader then reports)."""
    lists = read_lists(root, split)
    sig = []
    for names in zip(*(lists[m] for m in MODALITIES)):
        for m, name in zip(MODALITIES, names):
            try:
                st = os.stat(os.path.join(root, split, m, name))
                sig.append((st.st_size, st.st_mtime_ns))
            except FileNotFoundError:
                sig.append((-1, -1))
    return np.asarray(sig, dtype=np.int64).tobytes()


class WindowBatch(list):
    """A list of per-window dicts (views into ``batched``), as ``__getitems__`` returns."""

    def __init__(self, batched: dict[str, torch.Tensor]) -> None:
        n = len(next(iter(batched.values())))
        super().__init__({k: v[i] for k, v in batched.items()} for i in range(n))
        self.batched = batched


def collate_windows(batch: Any) -> dict[str, torch.Tensor]:
    """``collate_fn`` for OGMWindowDataset: passes a pre-stacked batch through (fast path),
    falls back to torch's default collation otherwise."""
    if isinstance(batch, WindowBatch):
        return batch.batched
    from torch.utils.data import default_collate

    return default_collate(batch)


class OGMWindowDataset(Dataset):
    """Torch Dataset of past/future OGM windows (see the module docstring for the item keys).

    Parameters
    ----------
    root: dataset root in the OGM-Turtlebot2 layout (real or collected by ``forte-gym collect``).
    split: "train", "val" or "test".
    mode: "forte" (default) or "scope" (adds the per-step-frame SCOPE view).
    tau: past and future length (10). stride: step between window starts (1 = every frame).
    dt: control period in s (0.1, the datasets are 10 Hz).
    grid, static_params: OGM geometry and the static-map sensor model.
    sensor: the LiDAR of the scans (None: the one ``meta.json`` declares, else the default);
        every scan is checked to hold its beam count, and its beam angles build the OGMs.
    max_pose_jump: without an episode file, cut the sequence where consecutive positions jump
        by more than this many metres (None: one continuous sequence, as SOGMP does).
    cache_dir: where to keep the packed cache (default ``<root>/<split>/.forte_cache``).
    rebuild: rebuild the cache even if a matching one exists.
    workers: processes for building the cache (default: min(2, cpu count)).
    progress: show progress bars while packing.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        split: str = "train",
        mode: str = "forte",
        tau: int = 10,
        stride: int = 1,
        dt: float = CONTROL_DT,
        grid: GridSpec = DEFAULT_GRID,
        static_params: StaticMapParams = DEFAULT_STATIC_MAP,
        sensor: SensorSpec | None = None,
        max_pose_jump: float | None = None,
        cache_dir: str | os.PathLike | None = None,
        rebuild: bool = False,
        workers: int | None = None,
        progress: bool = True,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if (tau * grid.size * grid.size) % 8:
            raise ValueError("tau * H * W must be a multiple of 8 for bit packing")
        self.root, self.split, self.mode = Path(root), split, mode
        self.tau, self.stride, self.dt, self.grid, self.static_params = tau, stride, dt, grid, static_params
        self.max_pose_jump = max_pose_jump
        self.sensor = declared_sensor(self.root) if sensor is None else sensor
        key = self._cache_key()
        base = Path(cache_dir) if cache_dir is not None else self.root / split / ".forte_cache"
        self.cache = base / key
        if rebuild and self.cache.exists():
            shutil.rmtree(self.cache)
        if not (self.cache / "done.json").is_file():
            self._build(workers, progress)
        self._open()

    def _open(self) -> None:
        c = self.cache
        self.scans = np.load(c / "scans.npy", mmap_mode="r")
        self.positions = np.load(c / "positions.npy", mmap_mode="r")
        self.velocities = np.load(c / "velocities.npy", mmap_mode="r")
        self.starts = np.load(c / "starts.npy")
        self.frames = np.load(c / "frames.npy", mmap_mode="r")
        self._past = np.load(c / "past_bits.npy", mmap_mode="r")
        self._future = np.load(c / "future_bits.npy", mmap_mode="r")
        self._static = np.load(c / "static_u8.npy", mmap_mode="r")
        self.info = json.loads((c / "done.json").read_text())

    _MAPS = ("scans", "positions", "velocities", "starts", "frames", "_past", "_future", "_static", "info")

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the memory maps (DataLoader workers under spawn reopen them)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._MAPS}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._open()

    # -- cache ---------------------------------------------------------------------------
    def _cache_key(self) -> str:
        """Hash of everything the cache depends on: the list, episode and meta files, the size and
        modification time (ns) of every listed .npy, and every parameter."""
        h = hashlib.sha1()
        lists = list(dict.fromkeys(list_files(self.root, self.split).values()))  # 3 files, or 1 legacy list
        for f in (*lists, self.root / self.split / "episodes.csv", self.root / "meta.json"):
            h.update(f.read_bytes() if f.is_file() else b"absent:" + f.name.encode())
        h.update(input_files_signature(self.root, self.split))
        cfg = dict(v=CACHE_VERSION, tau=self.tau, stride=self.stride, dt=self.dt, grid=asdict(self.grid),
                   static=asdict(self.static_params), sensor=asdict(self.sensor), jump=self.max_pose_jump)
        h.update(json.dumps(cfg, sort_keys=True).encode())
        return f"v{CACHE_VERSION}-{h.hexdigest()[:16]}"

    def _build(self, workers: int | None, progress: bool) -> None:
        tmp = self.cache.with_name(self.cache.name + f".tmp{os.getpid()}")
        if tmp.exists():
            shutil.rmtree(tmp)
        try:
            tmp.mkdir(parents=True)
        except OSError as exc:
            raise OSError(f"cannot create the dataset cache {tmp} ({exc}); pass cache_dir=") from exc
        data = read_split(self.root, self.split, progress=progress, sensor=self.sensor)
        episodes = data.episodes
        if self.max_pose_jump is not None and not data.has_boundaries:
            episodes = split_on_pose_jumps(episodes, data.positions, self.max_pose_jump)
        starts = window_starts(episodes, 2 * self.tau, self.stride)
        np.save(tmp / "scans.npy", data.scans)
        np.save(tmp / "positions.npy", data.positions)
        np.save(tmp / "velocities.npy", data.velocities)
        np.save(tmp / "starts.npy", starts)
        np.save(tmp / "episodes.npy", episodes)
        n, cells = len(starts), self.grid.size * self.grid.size
        nb = self.tau * cells // 8
        out = dict(
            frames=np.lib.format.open_memmap(tmp / "frames.npy", "w+", np.float64, (n, 3)),
            past=np.lib.format.open_memmap(tmp / "past_bits.npy", "w+", np.uint8, (n, nb)),
            fut=np.lib.format.open_memmap(tmp / "future_bits.npy", "w+", np.uint8, (n, nb)),
            stat=np.lib.format.open_memmap(tmp / "static_u8.npy", "w+", np.uint8, (n, cells)),
        )
        chunk = 512
        jobs = [(str(tmp), lo, min(lo + chunk, n), self.tau, self.dt, asdict(self.grid), asdict(self.static_params),
                 asdict(self.sensor)) for lo in range(0, n, chunk)]
        workers = min(2, os.cpu_count() or 1) if workers is None else workers
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n, desc=f"pack {self.split} windows", unit="win", leave=False)

        def store(res: tuple) -> None:
            lo, fr, pa, fu, st = res
            sl = slice(lo, lo + len(fr))
            out["frames"][sl], out["past"][sl], out["fut"][sl], out["stat"][sl] = fr, pa, fu, st
            if bar is not None:
                bar.update(len(fr))

        if workers > 1 and len(jobs) > 1:
            import multiprocessing as mp

            with mp.get_context("fork").Pool(workers) as pool:
                for res in pool.imap_unordered(_build_chunk, jobs):
                    store(res)
        else:
            for job in jobs:
                store(_build_chunk(job))
        if bar is not None:
            bar.close()
        for a in out.values():
            a.flush()
        out.clear()  # close the memmaps before renaming
        info = dict(version=CACHE_VERSION, split=self.split, frames=len(data.scans), windows=n,
                    episodes=len(episodes), has_boundaries=data.has_boundaries, tau=self.tau,
                    stride=self.stride, root=str(self.root))
        (tmp / "done.json").write_text(json.dumps(info, indent=2))
        if self.cache.exists():  # another process finished first
            shutil.rmtree(tmp)
        else:
            tmp.rename(self.cache)

    # -- access --------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.starts)

    def window_start(self, i: int) -> int:
        """Index (in list-file order) of the first frame of window i; frame t is start + tau - 1."""
        return int(self.starts[i])

    def _unpack(self, bits: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
        g = self.grid.size
        return np.unpackbits(bits, axis=-1).reshape(*lead, self.tau, g, g).astype(np.float32)

    def get_batch(self, indices: Any) -> dict[str, torch.Tensor]:
        """A batch of windows as stacked tensors (faster than collating items)."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        order = np.argsort(idx, kind="stable")
        inv = np.empty_like(order)
        inv[order] = np.arange(len(idx))
        srt = idx[order]  # sorted reads from the memmaps, then restore the order
        g, t2 = self.grid.size, 2 * self.tau
        rows = self.starts[srt][:, None] + np.arange(t2)[None]
        stat = self._static[srt][inv].reshape(-1, g, g).astype(np.float32) * np.float32(1.0 / 255.0)
        b = dict(
            past_ogm=self._unpack(self._past[srt][inv], (len(idx),)),
            static_map=stat,
            static_binary=(stat > self.static_params.threshold).astype(np.float32),
            future_ogm=self._unpack(self._future[srt][inv], (len(idx),)),
            frame=self.frames[srt][inv].astype(np.float32),
            poses=self.positions[rows][inv].astype(np.float32),
            velocities=self.velocities[rows][inv].astype(np.float32),
            scans=self.scans[rows][inv].astype(np.float32),
        )
        if self.mode == "scope":
            sc = [self._scope(int(i)) for i in idx]
            for k in sc[0]:
                b[k] = np.stack([s[k] for s in sc]).astype(np.float32)
        return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in b.items()}

    def __getitems__(self, indices: list[int]) -> WindowBatch:
        """Batched fetch used by ``torch.utils.data.DataLoader`` (torch >= 2.1).

        Returns per-window views of one stacked batch; with ``collate_fn=collate_windows`` the
        DataLoader hands out that stacked batch directly (no second copy).
        """
        return WindowBatch(self.get_batch(indices))

    def _scope(self, i: int) -> dict[str, np.ndarray]:
        s, t2 = int(self.starts[i]), 2 * self.tau
        return scope_window(np.asarray(self.scans[s : s + t2]), np.asarray(self.positions[s : s + t2]),
                            np.asarray(self.velocities[s : s + t2]), self.tau, self.dt, self.grid, self.sensor)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        n = len(self.starts)
        if not -n <= i < n:
            raise IndexError(f"window {i} out of range for {n} windows")
        i = i % n
        s, t2, g = int(self.starts[i]), 2 * self.tau, self.grid.size
        stat = self._static[i].reshape(g, g).astype(np.float32) * np.float32(1.0 / 255.0)
        item = dict(
            past_ogm=self._unpack(self._past[i], ()),
            static_map=stat,
            static_binary=(stat > self.static_params.threshold).astype(np.float32),
            future_ogm=self._unpack(self._future[i], ()),
            frame=np.asarray(self.frames[i], dtype=np.float32),
            poses=np.asarray(self.positions[s : s + t2], dtype=np.float32),
            velocities=np.asarray(self.velocities[s : s + t2], dtype=np.float32),
            scans=np.array(self.scans[s : s + t2], dtype=np.float32),
        )
        if self.mode == "scope":
            item.update({k: v.astype(np.float32) for k, v in self._scope(i).items()})
        return {k: torch.from_numpy(v) for k, v in item.items()}

    def history(self, i: int) -> History:
        """The past half of window i as the :class:`History` a predictor sees (float64 poses)."""
        s = int(self.starts[i])
        return window_history(np.array(self.scans[s : s + self.tau]), self.positions[s : s + self.tau],
                              self.velocities[s : s + self.tau], self.tau, self.dt, self.sensor)

    def future(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The future half of window i: (scans (tau, n), true poses (tau, 3))."""
        s = int(self.starts[i]) + self.tau
        return np.array(self.scans[s : s + self.tau]), np.array(self.positions[s : s + self.tau], dtype=np.float64)
