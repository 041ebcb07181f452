"""Validation IoU of SCOPE-family weights beside copy-last (the numbers of docs/baselines_scope.md).

The rollout IoU at k = 1 and k = 10 and its mean over k (one sample, float32), on validation
windows chosen as ``train-scope`` chooses them (``--windows`` of them, seed 0), with the
baselines' inputs (straight-line frames, the published static map). ``--old-block`` runs the
network with the residual skip it had before issue 26 (x + block(x) instead of relu(x) +
block(x)), to show what the shipped weights gave on the network they were trained on.
One JSON line per weights file on stdout::

    python docs/results/scope/val_iou.py --data data/ogm --method scope --windows 64 \
        baselines/assets/scope.safetensors runs/scope_ft/scope.safetensors
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # this checkout's packages, not an installed copy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("weights", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--method", required=True)
    p.add_argument("--windows", type=int, default=64)
    p.add_argument("--old-block", action="store_true", help="the pre-fix residual skip x + block(x)")
    a = p.parse_args()
    torch.set_num_threads(1)

    from baselines.scope import model
    from baselines.scope.checkpoint import load_network
    from baselines.scope.train import one_step_batch, rollout_batch, validation_scores
    from forte_gym.data.dataset import OGMWindowDataset

    if a.old_block:
        model.Residual.forward = lambda self, x: x + self.block(x)
    val = OGMWindowDataset(a.data, "val", progress=False)
    roll_ds = OGMWindowDataset(a.data, "val", mode="scope", progress=False)
    rs = np.random.default_rng(0 + 12345)  # ScopeTrainConfig.seed 0, as train_scope picks them
    idx = np.sort(rs.choice(len(val), min(a.windows, len(val)), replace=False))
    with_static = a.method == "scope++"
    one = one_step_batch(val, idx, with_static, val.sensor)
    roll = rollout_batch(roll_ds, idx, with_static, val.sensor, 10)
    for w in a.weights:
        net, _ = load_network(w, a.method)
        s = validation_scores(net, one, roll, bf16=False, seed=0)
        print(json.dumps({"weights": w, "method": a.method, "old_block": a.old_block, "windows": len(idx),
                          **{k: round(v, 4) for k, v in s.items()}}), flush=True)


if __name__ == "__main__":
    main()
