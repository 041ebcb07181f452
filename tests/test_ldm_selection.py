"""Checkpoint selection of the LDM's denoiser stage (forte_gym.prediction.ldm.selection)."""
from __future__ import annotations

import csv
import json

import pytest
import torch

from forte_gym.prediction.ldm import load_model
from forte_gym.prediction.ldm.checkpoint import load_tensors
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.selection import select_checkpoint, selection_score
from forte_gym.prediction.ldm.train import TrainConfig, Trainer

# a hand-made val_log.csv: A copies the last scan well (high IoU, no motion), B forecasts motion,
# C marks everything (recall near 1, precision near 0), D has no motion columns
LOG = [
    {"step": "100", "iou_6_10": "0.80", "new_recall@0.2_5": "0.05", "new_precision@0.2_5": "0.50"},
    {"step": "200", "iou_6_10": "0.75", "new_recall@0.2_5": "0.40", "new_precision@0.2_5": "0.45"},
    {"step": "300", "iou_6_10": "0.60", "new_recall@0.2_5": "0.95", "new_precision@0.2_5": "0.02"},
    {"step": "400", "iou_6_10": "0.55", "new_recall@0.2_5": "", "new_precision@0.2_5": ""},
]


def test_selection_picks_the_better_motion_checkpoint_on_a_hand_made_log():
    assert select_checkpoint(LOG)["step"] == "200"  # new-cell F1 at 0.2, k = 5 (the default)
    assert selection_score(LOG[1]) == pytest.approx(2 * 0.40 * 0.45 / 0.85)
    assert select_checkpoint(LOG, "iou_6_10")["step"] == "100"  # the former criterion
    assert select_checkpoint(LOG, "new_recall@0.2_5")["step"] == "300"  # recall alone is gamed by C
    assert select_checkpoint(LOG, "final")["step"] == "400"
    assert select_checkpoint(LOG[3:]) is None and select_checkpoint([]) is None



def test_trainer_ships_the_selected_snapshot(tmp_path):
    from tests.test_ldm_training import TINY

    cfg = TrainConfig(out=str(tmp_path), ae_minutes=1.0, ldm_minutes=1.0, ae_max_steps=4, ldm_max_steps=5, ae_batch=16,
                      ldm_batch=4, val_windows=4, val_every_s=0.0, progress=False, log_every=1, warmup_steps=2,
                      select_metric="iou_1")
    Trainer(cfg, TINY, synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)).run()
    rows = list(csv.DictReader(open(tmp_path / "val_log.csv")))
    assert len(rows) >= 3  # validated along the stage and at its end
    top = max(float(r["iou_1"]) for r in rows)
    best = [r for r in rows if float(r["iou_1"]) == top][-1]  # the latest of equal ones wins
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["selected"]["metric"] == "iou_1" and state["selected"]["step"] == int(best["step"])
    assert state["selected"]["score"] == pytest.approx(float(best["iou_1"]))
    shipped, meta = load_model(tmp_path / "ldm_ogm.safetensors")
    kept = load_tensors(tmp_path / "ldm_best.safetensors")
    for k, v in shipped.state_dict().items():
        torch.testing.assert_close(v, kept[k], rtol=0, atol=0)
    assert meta["selected"]["step"] == int(best["step"])
