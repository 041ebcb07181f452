"""SCOPE++'s static map against the published procedure on windows of a collected dataset.

Occupied-cell IoU (summed over the windows) of ``baselines.scope.inputs.scope_static_maps``
against the independent torch re-implementation of TempleRAIL's ``LocalMap.update`` /
``to_prob_occ_map`` / ``bresenhamline`` in ``tests/test_baselines_scope_static_map.py``, in
the frames F^_{t+1} and F^_{t+10}; beside it the map this project built before issue 26 (ray
casting every beam shorter than 20 m, occupied winning). Windows: ``--windows`` past halves
spread evenly over the split's episodes::

    python docs/results/scope/static_map_check.py --data data/ogm --split val --windows 40
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))  # this checkout's packages, not an installed copy


def _reference_module():
    spec = importlib.util.spec_from_file_location("ref_static", ROOT / "tests" / "test_baselines_scope_static_map.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--windows", type=int, default=40)
    a = p.parse_args()
    torch.set_num_threads(1)
    from baselines.scope.inputs import SCOPE_STATIC_MAP, scope_static_maps
    from forte_gym.data.dataset import window_starts
    from forte_gym.data.layout import read_split
    from forte_gym.geometry import se2_relative
    from forte_gym.mapping.alignment import align_scans, scope_prediction_frames
    from forte_gym.mapping.static_map import static_map_from_aligned

    ref = _reference_module()
    sp = read_split(a.data, a.split)
    starts = window_starts(sp.episodes, 20)
    starts = starts[np.linspace(0, len(starts) - 1, a.windows).round().astype(int)]
    angles = torch.linspace(-(135 * np.pi / 180), 135 * np.pi / 180, sp.sensor.n_beams)
    counts = {k: {"new": [0, 0], "old": [0, 0], "cells_ref": 0} for k in (1, 10)}
    for s in starts:
        sc, po, ve = sp.scans[s : s + 10], sp.positions[s : s + 10], sp.velocities[s : s + 10]
        frames = scope_prediction_frames(po, ve, 10)
        for k in (1, 10):
            f = frames[k - 1]
            rel = se2_relative(f, po)
            r = ref.reference_static_map_torch(torch.from_numpy(sc)[None], *(torch.from_numpy(rel[None, :, i]).float()
                                               for i in range(3)), angles)[0].numpy() > 0
            new = scope_static_maps(sc, po, f[None], sp.sensor.angles, sp.sensor.max_range)[0] > 0
            hits = align_scans(sc, po, f, angles=sp.sensor.angles, max_range=sp.sensor.max_range)
            old = static_map_from_aligned(sc, rel, hits, SCOPE_STATIC_MAP, angles=sp.sensor.angles,
                                          max_range=sp.sensor.max_range)[1] > 0
            for name, m in (("new", new), ("old", old)):
                counts[k][name][0] += int((m & r).sum())
                counts[k][name][1] += int((m | r).sum())
            counts[k]["cells_ref"] += int(r.sum())
    out = {"data": a.data, "split": a.split, "windows": len(starts)}
    for k, c in counts.items():
        out[f"k{k}"] = {"iou_vs_reference": round(c["new"][0] / max(c["new"][1], 1), 4),
                        "iou_old_vs_reference": round(c["old"][0] / max(c["old"][1], 1), 4),
                        "reference_occupied_cells_per_window": round(c["cells_ref"] / len(starts), 1)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
