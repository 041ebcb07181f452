"""SCOPE++'s static map against the published procedure (TempleRAIL SOGMP++ ``local_occ_grid_map.py``
``LocalMap.update`` / ``to_prob_occ_map`` and ``bresenham_torch.py``): a hand-worked scan, and
an independent torch re-implementation of that procedure on 40 windows."""
from __future__ import annotations

import numpy as np
import torch

from baselines.scope.inputs import (
    endpoint_cells,
    reference_free_cells,
    robot_cell,
    scope_static_map,
    scope_static_maps,
)
from forte_gym.data.synthetic import synthetic_episode
from forte_gym.geometry import se2_relative
from forte_gym.mapping.alignment import scope_prediction_frames
from forte_gym.spec import DEFAULT_SENSOR

# ------------------------------------------------------------------------------------------
# a hand-worked scan. Robot cell r = (0, 32); endpoint cells e1 (4, 34), e2 (2, 32), e3 (2, 33),
# e4 (0, 36), e5 (6, 30). The longest line is e5's (Chebyshev 6), so every line runs k = 1..6:
#   e1: slope (-1, -1/2): (3, 33.5 -> 34), (2, 33), (1, 32.5 -> 32), (0, 32), then row -1, -2
#   e2: slope (-1, 0):    (1, 32), (0, 32), then rows -1 .. -4
#   e3: slope (-1, -1/2): (1, 32.5 -> 32), (0, 32), then rows < 0
#   e4: slope (0, -1):    (0, 35), (0, 34), (0, 33), (0, 32), (0, 31), (0, 30)  <- runs on past r
#   e5: slope (-1, 1/3):  (5, 30), (4, 31), (3, 31), (2, 31), (1, 32), (0, 32)
# (x.5 rounds half to even, as torch.round). Free: those 13 in-grid cells; e3 lies on e1's line,
# so free overwrites it; occupied: e1, e2, e4, e5.
ROBOT = (0, 32)
ENDS = [(4, 34), (2, 32), (2, 33), (0, 36), (6, 30)]
FREE = {(3, 34), (2, 33), (1, 32), (0, 32), (0, 35), (0, 34), (0, 33), (0, 31), (0, 30), (5, 30), (4, 31), (3, 31),
        (2, 31)}
OCCUPIED = {(4, 34), (2, 32), (0, 36), (6, 30)}


def _cells(mask: np.ndarray) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in np.argwhere(mask)}


def test_bresenham_lines_of_a_hand_made_scan():
    free = reference_free_cells(np.array(sorted(ENDS)), np.array(ROBOT))
    assert _cells(free) == FREE


def _hand_scan():
    """Beams from the robot at (0.05, 0.05, 0) (cell (0, 32)) to the centres of ENDS, plus one
    beam whose endpoint (7.05, 0.05) lies outside the grid and one without a return (20 m)."""
    d = np.array([[0.1 * i, 0.1 * (j - 32)] for i, j in ENDS] + [[7.0, 0.0], [0.0, -20.0]])
    return np.hypot(d[:, 0], d[:, 1]).astype(np.float32), np.arctan2(d[:, 1], d[:, 0])


def test_static_map_of_a_hand_made_scan():
    """Two identical scans: the four occupied cells get two occupied marks (p = 0.845 >= 0.8),
    e3 two free marks; the beam ending outside the grid frees nothing (the old ray casting
    freed row 0..63 of column 32 along it and kept e3 occupied)."""
    scan, angles = _hand_scan()
    pose = np.array([0.05, 0.05, 0.0])
    assert robot_cell(pose).tolist() == list(ROBOT)
    assert _cells(np.zeros((64, 64), bool) | _mask(endpoint_cells(scan, pose, angles, 20.0))) == set(ENDS)
    static = scope_static_map(np.stack([scan, scan]), np.stack([pose, pose]), angles, 20.0)
    assert _cells(static > 0) == OCCUPIED
    once = scope_static_map(scan[None], pose[None], angles, 20.0)
    assert not once.any()  # one occupied mark is p = 0.7 < 0.8


def _mask(cells: np.ndarray) -> np.ndarray:
    m = np.zeros((64, 64), bool)
    m[cells[:, 0], cells[:, 1]] = True
    return m


# ------------------------------------------------------------------------------------------
# an independent re-implementation of the published procedure, in torch float32 and in its
# order of operations: all (batch, time) endpoint maps at once, then one Bresenham batch per map


def _ref_bresenham(start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    """Points (N * L, 2) from each start (N, 2) toward end (N, 2), k = 1..L, L the longest line."""
    max_iter = int(torch.amax(torch.abs(end - start)))
    slope = end - start
    scale = torch.amax(torch.abs(slope), dim=1).reshape(-1, 1)
    zero = (scale == 0).all(1)
    scale[zero] = 1
    nslope = slope / scale
    nslope[zero] = 0
    steps = torch.arange(1, max_iter + 1).repeat(2, 1).T
    return torch.round(start[:, None, :] + nslope[:, None, :] * steps).to(start.dtype).reshape(-1, 2)


def reference_static_map_torch(scans, x_odom, y_odom, th_odom, angles) -> torch.Tensor:
    """(B, T, n) scans, (B, T) sensor poses in the target frame -> (B, 64, 64) binary map."""
    b, t, _ = scans.shape
    x = x_odom[..., None] + scans * torch.cos(angles + th_odom[..., None])
    y = y_odom[..., None] + scans * torch.sin(angles + th_odom[..., None])
    r = torch.floor((x - 0.0) / 0.1).to(int)
    c = torch.floor((y - -3.2) / 0.1).to(int)
    ok = (r < 64) & (c < 64) & (r >= 0) & (c >= 0)
    idx = torch.nonzero(ok)
    binary = torch.zeros(b, t, 64, 64)
    binary[idx[:, 0], idx[:, 1], r[ok], c[ok]] = 1
    occ = binary.clone()
    for i in range(b):
        for j in range(t):
            end = torch.nonzero(binary[i, j])
            if end.size(0) == 0:
                continue
            r0 = torch.floor((x_odom[i, j] - 0.0) / 0.1).to(int)
            c0 = torch.floor((y_odom[i, j] - -3.2) / 0.1).to(int)
            start = torch.stack([r0, c0])[None].expand(end.shape[0], 2)
            pts = _ref_bresenham(end, start)
            v = (pts[:, 0] < 64) & (pts[:, 1] < 64) & (pts[:, 0] >= 0) & (pts[:, 1] >= 0)
            occ[i, j, pts[v, 0], pts[v, 1]] = -1
    logodds = torch.zeros(b, t, 64, 64)
    l_free, l_occ = torch.log(torch.tensor(0.3 / 0.7)), torch.log(torch.tensor(0.7 / 0.3))
    logodds[occ == -1] += l_free
    logodds[occ == 1] += l_occ
    prob = 1 - 1 / (1 + torch.exp(logodds.sum(1)))
    return (prob >= 0.8).float()


def _windows(n_windows: int = 40, seed: int = 0):
    """(scans (10, n), poses (10, 3), velocities (10, 2)) past halves of synthetic windows."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n_windows:
        scans, poses, vels = synthetic_episode(rng, 40)
        out += [(scans[s : s + 10], poses[s : s + 10], vels[s : s + 10]) for s in (0, 10, 20, 30)]
    return out[:n_windows]


def occupied_iou_vs_reference(windows, ks=(1, 10)) -> dict[int, float]:
    """Occupied-cell IoU (summed over the windows) of :func:`scope_static_maps` against the torch
    re-implementation, in the frames F^_{t+k} of ``ks``."""
    angles = torch.linspace(-(135 * np.pi / 180), 135 * np.pi / 180, DEFAULT_SENSOR.n_beams)
    inter = {k: 0 for k in ks}
    union = {k: 0 for k in ks}
    for scans, poses, vels in windows:
        frames = scope_prediction_frames(poses, vels, max(ks))
        for k in ks:
            ours = scope_static_maps(scans, poses, frames[k - 1][None], DEFAULT_SENSOR.angles, DEFAULT_SENSOR.max_range)[0]
            rel = torch.from_numpy(se2_relative(frames[k - 1], poses)).float()
            ref = reference_static_map_torch(torch.from_numpy(np.asarray(scans, np.float32))[None], rel[None, :, 0],
                                             rel[None, :, 1], rel[None, :, 2], angles)[0].numpy()
            inter[k] += int(((ours > 0) & (ref > 0)).sum())
            union[k] += int(((ours > 0) | (ref > 0)).sum())
    return {k: inter[k] / max(union[k], 1) for k in ks}


def test_hand_made_scan_through_the_torch_reference():
    scan, angles = _hand_scan()
    sc = torch.from_numpy(np.stack([scan, scan]))[None]
    z = torch.zeros(1, 2)
    ref = reference_static_map_torch(sc, z + 0.05, z + 0.05, z, torch.from_numpy(angles).float())[0].numpy()
    assert _cells(ref > 0) == OCCUPIED


def test_static_map_matches_the_reference_procedure_on_40_windows():
    iou = occupied_iou_vs_reference(_windows(40))
    assert min(iou.values()) >= 0.99, iou


# ------------------------------------------------------------------------------------------
# the baselines' inputs use SCOPE's straight-line frames and this static map


def test_predictor_inputs_use_the_straight_line_frames_and_the_static_map():
    from baselines.scope.inputs import prepare_inputs
    from forte_gym.mapping.alignment import align_scans
    from forte_gym.mapping.history import History

    scans, poses, vels = _windows(1, seed=3)[0]
    vels = vels.copy()
    vels[-1] = [0.5, 0.9]  # turning
    inp = prepare_inputs(History(scans, poses, vels), 10, with_static=True)
    x, y, th = poses[-1]
    np.testing.assert_allclose(inp.frames[9], [x + 0.5 * np.cos(th), y + 0.5 * np.sin(th),
                                               np.arctan2(np.sin(th + 0.9), np.cos(th + 0.9))], atol=1e-9)
    np.testing.assert_array_equal(inp.aligned[9], align_scans(scans, poses, inp.frames[9]))
    rel = se2_relative(inp.frames[9], poses)
    np.testing.assert_array_equal(inp.static[9], scope_static_map(scans, rel, DEFAULT_SENSOR.angles, 20.0))


def test_training_batch_is_in_the_straight_line_frame(tmp_path):
    from baselines.scope.train import one_step_batch
    from forte_gym.data import DatasetWriter
    from forte_gym.data.dataset import OGMWindowDataset
    from forte_gym.mapping.alignment import align_scans

    w = DatasetWriter(tmp_path)
    rng = np.random.default_rng(4)
    w.add_episode("train", *synthetic_episode(rng, 30))
    w.close()
    ds = OGMWindowDataset(tmp_path, "train", progress=False)
    b = one_step_batch(ds, np.array([0, 5]), True, DEFAULT_SENSOR)
    raw = ds.get_batch(np.array([5]))
    sc, po, ve = (raw[k][0].numpy().astype(np.float64) for k in ("scans", "poses", "velocities"))
    frame = scope_prediction_frames(po[:10], ve[:10], 1)[0]
    np.testing.assert_array_equal(b["past"][1].numpy(), align_scans(sc[:10], po[:10], frame))
    np.testing.assert_array_equal(b["target"][1].numpy(), align_scans(sc[10:11], po[10:11], frame)[0])
    np.testing.assert_array_equal(b["static"][1].numpy(),
                                  scope_static_maps(sc[:10], po[:10], frame[None], DEFAULT_SENSOR.angles, 20.0)[0])
