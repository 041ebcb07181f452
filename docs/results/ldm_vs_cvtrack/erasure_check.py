"""Does the LDM erase cv-track's moving cells through its autoencoder, or through the residual?

The check behind docs/forecast_calibration.md ("What erases them"): 150 validation windows of
data/ogm_pedsim_visible (made by `forte-gym collect --out data/ogm_pedsim_visible --crowd-model pedsim
--robot-interaction visible`). Of the cells cv-track moves a walker into (p >= 0.5, off the last OGM
dilated by a cell) it counts those the autoencoder's round trip of cv-track's forecast keeps, those the
LDM's max and mean of 8 samples keep, and how many of the kept and erased ones are truly occupied.

    python docs/results/ldm_vs_cvtrack/erasure_check.py [DDIM steps, 0 = the weights' own] [LDM weights]
"""
import sys

import numpy as np
import torch
from scipy import ndimage

from forte_gym.data.dataset import OGMWindowDataset
from forte_gym.mapping.pipeline import prepare_forte_inputs
from forte_gym.prediction.base import make_predictor
from forte_gym.prediction.ldm.model import cvtrack_forecast

torch.set_num_threads(1)
ds = OGMWindowDataset("data/ogm_pedsim_visible", "val")
steps = int(sys.argv[1]) if len(sys.argv) > 1 else 0
weights = {"weights": sys.argv[2]} if len(sys.argv) > 2 else {}
ldm = make_predictor("ldm", aggregate="max", num_steps=steps or None, **weights)
m = ldm.model
tot = dict.fromkeys(["cv", "ae", "ldm", "ldm_mean", "kept", "kept_true", "erased", "erased_true"], 0)
for i in np.linspace(0, len(ds) - 1, 150).astype(int):
    inp = prepare_forte_inputs(ds.history(int(i)), ldm.grid)
    past = torch.as_tensor(np.asarray(inp.past_ogm, np.float32))[None]
    static = torch.as_tensor(np.asarray(inp.static_prob, np.float32))[None]
    cv = cvtrack_forecast(past, static, 10)  # (1, 10, 64, 64)
    with torch.no_grad():
        ae = m.decode_latents(m.encode_latents(cv)).reshape(1, 10, 64, 64)[0].numpy()
    mx, samples = ldm.forecast_from_inputs(inp.past_ogm, inp.static_prob, 8, torch.Generator().manual_seed(int(i)))
    last = ndimage.binary_dilation(np.asarray(inp.past_ogm[-1]) >= 0.5, iterations=1)
    moving = (cv[0].numpy() >= 0.5) & ~last[None]
    truth = ndimage.binary_dilation(ds[int(i)]["future_ogm"].numpy() >= 0.5, structure=np.ones((1, 3, 3), bool))
    kept, erased = moving & (mx >= 0.5), moving & (mx < 0.5)
    tot["cv"] += moving.sum()
    tot["ae"] += (moving & (ae >= 0.5)).sum()
    tot["ldm"] += kept.sum()
    tot["ldm_mean"] += (moving & (samples.mean(0) >= 0.5)).sum()
    tot["kept"] += kept.sum()
    tot["kept_true"] += (kept & truth).sum()
    tot["erased"] += erased.sum()
    tot["erased_true"] += (erased & truth).sum()
print({k: int(v) for k, v in tot.items()})
print(f"of cv-track's moved cells: AE round trip keeps {tot['ae'] / tot['cv']:.3f}, LDM max of 8 keeps "
      f"{tot['ldm'] / tot['cv']:.3f}, LDM mean keeps {tot['ldm_mean'] / tot['cv']:.3f}")
print(f"truly occupied (within one cell): of those the LDM keeps {tot['kept_true'] / tot['kept']:.3f}, "
      f"of those it erases {tot['erased_true'] / tot['erased']:.3f}")
