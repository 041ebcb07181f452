"""Training of the SCOPE family on the project's budgeted loop (``forte_gym.prediction.ldm.loop``:
resumable safetensors state, CSV logs, progress bar, LR schedule, EMA), with the published
optimisation recipe as the default (``SCOPE_RECIPES``: "reference"; the project's earlier one is
"project").

As in TempleRAIL's ``train.py``, every network learns one step: the 10 past scans aligned to
SCOPE's constant-velocity frame F^_{t+1} (the straight-line frame of ``scope_prediction_frames``,
computed here from the window's raw scans, poses and velocities) -> the scan at t+1 placed
with its true pose in F^_{t+1}.

* SCOPE / SCOPE++: BCE summed over the cells and averaged over the batch, plus
  ``kl_weight`` (0.01) x the Monte-Carlo KL; SCOPE++ also reads the binary static map in F^_{t+1}
  (``inputs.scope_static_map``, the published Bresenham procedure on the window's scans).
* SO-SCOPE: BCE (summed, per batch) against a frozen SCOPE teacher's one-step output, no KL.

Validation every ``val_every_s``: the one-step BCE on validation windows, and the IoU at
k = 1 and k = tau of the re-aligned 10-step rollout (``rollout.triangular_rollout``, one
sample) beside copy-last's (the last past scan aligned to F^_{t+k}) on the same windows.
The exported predictor weights are ``<out>/<method file>.safetensors`` + ``.json`` (float32; the
trained weights, or their EMA where the recipe keeps one).
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from forte_gym.mapping.alignment import align_scans, scope_prediction_frames
from forte_gym.mapping.grid import DEFAULT_GRID
from forte_gym.prediction.ldm.checkpoint import write_json
from forte_gym.prediction.ldm.logs import CSVLog
from forte_gym.prediction.ldm.loop import BudgetedLoop, LoopSettings
from forte_gym.spec import CONTROL_DT, DEFAULT_SENSOR, SensorSpec

from .checkpoint import DEFAULT_WEIGHTS, load_network, save_network
from .inputs import SCOPE_STATIC_MAP, scope_static_maps
from .model import ScopeConfig, ScopeNet, SOScopeNet, build_network
from .rollout import triangular_rollout
from .uncertainty import fit_entropy_table

# The optimisation recipes of ``train-scope`` (ScopeTrainConfig.from_recipe). "reference" is
# TempleRAIL's published one (SOGMP/SCOPE ``train.py``): Adam with L2 weight decay 1e-3, the
# learning rate 1e-4 held, batch 128, 50 epochs, float32, the trained weights exported as they
# are; the default. "project" is what trained the weights shipped before it: lr 1e-3 with a
# 20-step warm-up and cosine decay to lr / 10 over the budget, batch 64, an EMA of the weights
# (0.995) exported, bfloat16 autocast (fast on CPUs with AMX, emulated and slow elsewhere).
# Both: windows drawn uniformly with replacement, step by step (the reference shuffles whole
# epochs; the same number of windows per epoch in expectation), no gradient clipping.
SCOPE_RECIPES: dict[str, dict[str, Any]] = {
    "reference": {"lr": 1e-4, "lr_schedule": "constant", "warmup_steps": 0, "batch": 128, "epochs": 50,
                  "ema_decay": 0.0, "weight_decay": 1e-3, "bf16": False},
    "project": {"lr": 1e-3, "lr_schedule": "cosine", "warmup_steps": 20, "batch": 64, "epochs": 0,
                "ema_decay": 0.995, "weight_decay": 1e-3, "bf16": True},
}


@dataclass(frozen=True)
class ScopeTrainConfig:
    """Budget, batch and optimizer of ``train-scope`` (minutes of wall clock). The defaults are
    the "reference" recipe of ``SCOPE_RECIPES``; ``from_recipe`` builds either."""

    method: str = "scope"
    out: str = "runs/scope"
    seed: int = 0
    recipe: str = "reference"  # the name of the recipe the optimiser fields below came from
    minutes: float = 25.0  # wall-clock budget (binds first on a CPU: 50 epochs are GPU hours)
    max_steps: int = 0  # 0 = budget (and epochs) only
    epochs: int = 50  # passes over the training windows (0 = none: budget only); caps the steps
    batch: int = 128  # windows per step
    lr: float = 1e-4  # Adam
    lr_schedule: str = "constant"  # "constant" (held) or "cosine" (warm-up, then to lr / 10)
    weight_decay: float = 1e-3  # Adam L2, as published
    warmup_steps: int = 0
    ema_decay: float = 0.0  # 0: export the trained weights; > 0: their EMA
    bf16: bool = False  # bfloat16 autocast (CPUs with AMX: about 4x faster a step; emulated elsewhere)
    teacher: str = ""  # SO-SCOPE: the frozen SCOPE teacher's weights
    init: str = ""  # start from these weights (.safetensors + .json of the same method): a fine-tune
    val_windows: int = 16
    val_every_s: float = 300.0
    ckpt_every_s: float = 120.0
    log_every: int = 5
    session_minutes: float = 0.0
    progress: bool = True

    def __post_init__(self) -> None:
        if self.recipe not in SCOPE_RECIPES:
            raise ValueError(f"recipe must be one of {sorted(SCOPE_RECIPES)}, got {self.recipe!r}")

    @classmethod
    def from_recipe(cls, recipe: str = "reference", **fields: Any) -> ScopeTrainConfig:
        """The recipe's optimiser settings, then ``fields`` on top (a field set to None keeps the recipe's)."""
        given = {k: v for k, v in fields.items() if v is not None}
        return cls(recipe=recipe, **{**SCOPE_RECIPES.get(recipe, {}), **given})  # __post_init__ checks the name

    def step_cap(self, n_windows: int) -> int:
        """The step limit: ``max_steps`` if set, else ``epochs`` passes over ``n_windows`` at
        ``batch`` windows a step (0: none)."""
        if self.max_steps > 0:
            return self.max_steps
        return self.epochs * -(-int(n_windows) // self.batch) if self.epochs > 0 else 0


# ------------------------------------------------------------------------------------------
# batches


def one_step_batch(ds: Any, idx: np.ndarray, with_static: bool, sensor: SensorSpec) -> dict[str, torch.Tensor]:
    """Windows ``idx`` -> ``past`` (B, 10, H, W) in SCOPE's F^_{t+1} (the straight-line frame,
    ``scope_prediction_frames``), ``target`` (B, H, W) the scan at t+1 placed with its true pose
    in that frame, and (``with_static``) ``static`` (B, H, W), SCOPE++'s binary static map there.
    A batch without raw scans (in-memory windows) uses its ``past_ogm`` / ``future_ogm[:, 0]`` /
    ``static_map`` >= 0.8 as they are."""
    b = ds.get_batch(idx)
    if "scans" not in b:
        out = {"past": b["past_ogm"].float(), "target": b["future_ogm"][:, 0].float()}
        if with_static:
            out["static"] = (b["static_map"] >= SCOPE_STATIC_MAP.threshold).float()
        return out
    tau, dt = b["past_ogm"].shape[1], float(getattr(ds, "dt", CONTROL_DT))
    scans, poses, vels = (b[k].numpy().astype(np.float64) for k in ("scans", "poses", "velocities"))
    past, target, static = [], [], []
    for sc, po, ve in zip(scans, poses, vels):
        frame = scope_prediction_frames(po[:tau], ve[:tau], 1, dt)[0]
        past.append(align_scans(sc[:tau], po[:tau], frame, DEFAULT_GRID, sensor.angles, sensor.max_range))
        target.append(align_scans(sc[tau : tau + 1], po[tau : tau + 1], frame, DEFAULT_GRID, sensor.angles,
                                  sensor.max_range)[0])
        if with_static:
            static.append(scope_static_maps(sc[:tau], po[:tau], frame[None], sensor.angles, sensor.max_range)[0])
    out = {"past": torch.from_numpy(np.stack(past)), "target": torch.from_numpy(np.stack(target))}
    if with_static:
        out["static"] = torch.from_numpy(np.stack(static))
    return out


def rollout_batch(ds: Any, idx: np.ndarray, with_static: bool, sensor: SensorSpec, tau: int) -> dict[str, torch.Tensor]:
    """Validation windows for the re-aligned rollout: ``aligned`` (B, tau, 10, H, W), ``truth``
    (B, tau, H, W) step k in F^_{t+k}, ``copy_last`` (B, tau, H, W) the last scan in F^_{t+k}, and
    (``with_static``) ``static`` (B, tau, H, W). Needs an ``OGMWindowDataset(mode="scope")``."""
    b = ds.get_batch(idx)
    aligned = b["past_ogm_scope"][:, :tau].float()
    out = {"aligned": aligned, "truth": b["future_ogm_scope"][:, :tau].float(), "copy_last": aligned[:, :, -1]}
    if with_static:
        t_past = aligned.shape[2]
        out["static"] = torch.from_numpy(np.stack([
            scope_static_maps(b["scans"][i, :t_past].numpy(), b["poses"][i, :t_past].numpy().astype(np.float64),
                              b["frames"][i, :tau].numpy().astype(np.float64), sensor.angles, sensor.max_range)
            for i in range(len(aligned))]))
    return out


# ------------------------------------------------------------------------------------------
# losses


def bce_sum(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """BCE summed over the cells, averaged over the batch: (B, H, W) x 2 -> scalar (float32)."""
    return F.binary_cross_entropy(pred.float().clamp(1e-6, 1 - 1e-6), target.float(), reduction="sum") / len(pred)


def scope_loss(net: ScopeNet, batch: dict[str, torch.Tensor], generator: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
    """SCOPE's beta-VAE loss: BCE(next OGM) + kl_weight x KL."""
    pred, kl = net(batch["past"], batch.get("static"), generator)
    bce = bce_sum(pred, batch["target"])
    return bce + net.cfg.kl_weight * kl.float(), {"bce": float(bce.detach()), "kl": float(kl.detach())}


def distillation_loss(student: SOScopeNet, teacher: ScopeNet, batch: dict[str, torch.Tensor],
                      generator: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
    """SO-SCOPE's loss: BCE against the frozen teacher's one-step output (one latent draw), no KL."""
    with torch.no_grad():
        soft, _ = teacher(batch["past"], batch.get("static"), generator)
    pred, _ = student(batch["past"])
    loss = bce_sum(pred, soft.detach())
    with torch.no_grad():
        bce = bce_sum(pred, batch["target"])
    return loss, {"bce": float(bce)}


# ------------------------------------------------------------------------------------------
# validation


def iou_per_step(pred: torch.Tensor, truth: torch.Tensor, threshold: float = 0.5) -> np.ndarray:
    """Mean IoU over windows per step: (B, tau, H, W) x 2 -> (tau,) (empty vs empty = 1)."""
    p, g = pred > threshold, truth > 0.5
    inter, union = (p & g).sum((-2, -1)).float(), (p | g).sum((-2, -1)).float()
    return torch.where(union > 0, inter / union.clamp_min(1), torch.ones_like(union)).mean(0).numpy()


@torch.no_grad()
def rollout_forecast(net: ScopeNet | SOScopeNet, roll: dict[str, torch.Tensor], bf16: bool,
                     generator: torch.Generator) -> torch.Tensor:
    """One-sample re-aligned rollout of the validation windows: (B, tau, H, W) float32."""
    net.eval()
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        return triangular_rollout(net, roll["aligned"], 1, generator, roll.get("static"))[:, 0].float()


@torch.no_grad()
def validation_scores(net: ScopeNet | SOScopeNet, one_step: dict[str, torch.Tensor], roll: dict[str, torch.Tensor],
                      bf16: bool, seed: int) -> dict[str, float]:
    """One-step val BCE and the rollout's IoU at k = 1 and k = tau beside copy-last's."""
    net.eval()
    gen = torch.Generator().manual_seed(seed)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        pred, _ = net(one_step["past"], one_step.get("static"), gen)
    fc = rollout_forecast(net, roll, bf16, gen)
    iou, copy = iou_per_step(fc, roll["truth"]), iou_per_step(roll["copy_last"], roll["truth"])
    return {"val_bce": float(bce_sum(pred, one_step["target"])), "iou_1": float(iou[0]), "iou_10": float(iou[-1]),
            "iou_mean": float(iou.mean()), "copy_last_1": float(copy[0]), "copy_last_10": float(copy[-1]),
            "copy_last_mean": float(copy.mean())}


# ------------------------------------------------------------------------------------------
# the run


def export_name(method: str) -> str:
    """File name of the exported weights (as shipped in ``baselines/assets``)."""
    return DEFAULT_WEIGHTS[method].name


def _networks(cfg: ScopeTrainConfig, model_cfg: ScopeConfig) -> tuple[Any, dict[str, Any], Any]:
    """``(network, the meta of its --init weights ({} without), the frozen SCOPE teacher of SO-SCOPE
    or None)`` of a run."""
    net = build_network(model_cfg)
    init_meta: dict[str, Any] = {}
    if cfg.init:
        init_net, init_meta = load_network(cfg.init, cfg.method)
        if init_net.cfg != model_cfg:
            raise ValueError(f"--init {cfg.init} is a {init_net.cfg} network, not {model_cfg}")
        net.load_state_dict(init_net.state_dict(), strict=True)
    teacher = None
    if cfg.method == "so-scope":
        if not cfg.teacher:
            raise ValueError("SO-SCOPE is distilled from a SCOPE teacher: pass teacher= (e.g. runs/scope/scope.safetensors)")
        teacher, _ = load_network(cfg.teacher, "scope")
        for p in teacher.parameters():
            p.requires_grad_(False)
    return net, init_meta, teacher


def train_scope(cfg: ScopeTrainConfig, train_ds: Any, val_ds: Any, val_roll_ds: Any | None = None,
                sensor: SensorSpec = DEFAULT_SENSOR, model_cfg: ScopeConfig | None = None, command: str = "") -> Path | None:
    """Train ``cfg.method`` on ``train_ds`` (``get_batch`` with ``past_ogm``/``future_ogm``), validate
    on ``val_ds`` (one step) and ``val_roll_ds`` (rollout; scope mode; None: no rollout IoU).
    Returns the exported weights, or None when ``session_minutes`` paused the run."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    model_cfg = model_cfg or ScopeConfig(method=cfg.method)
    net, init_meta, teacher = _networks(cfg, model_cfg)
    with_static = model_cfg.static_map
    rs = np.random.default_rng(cfg.seed + 12345)
    nv = min(cfg.val_windows, len(val_ds))
    val_idx = np.sort(rs.choice(len(val_ds), nv, replace=False))
    val_one = one_step_batch(val_ds, val_idx, with_static, sensor)
    val_roll = rollout_batch(val_roll_ds, val_idx, with_static, sensor, model_cfg.seq_len) if val_roll_ds is not None else None
    val_log = CSVLog(out / "val_log.csv", ["step", "elapsed_s", "val_bce", "iou_1", "iou_10", "iou_mean",
                                           "copy_last_1", "copy_last_10", "copy_last_mean"])
    scores: dict[str, float] = {}

    def on_val(ema_net, step: int, elapsed: float) -> None:
        if val_roll is None:
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                pred, _ = ema_net.eval()(val_one["past"], val_one.get("static"), torch.Generator().manual_seed(cfg.seed))
            scores.update(val_bce=float(bce_sum(pred, val_one["target"])))
        else:
            scores.update(validation_scores(ema_net, val_one, val_roll, cfg.bf16, cfg.seed))
        val_log.write({"step": step, "elapsed_s": elapsed, **scores})
        print(f"[{cfg.method}] val step {step}: " + ", ".join(f"{k} {v:.4f}" for k, v in scores.items()), flush=True)

    def loss_fn(np_rng, gen):
        idx = np.sort(np_rng.integers(0, len(train_ds), cfg.batch))
        batch = one_step_batch(train_ds, idx, with_static, sensor)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
            if teacher is not None:
                return distillation_loss(net, teacher, batch, gen)
            return scope_loss(net, batch, gen)

    settings = LoopSettings(seed=cfg.seed, warmup_steps=cfg.warmup_steps, weight_decay=cfg.weight_decay,
                            ema_decay=cfg.ema_decay, lr_schedule=cfg.lr_schedule, grad_clip=0.0, log_every=cfg.log_every,
                            val_every_s=cfg.val_every_s, ckpt_every_s=cfg.ckpt_every_s, progress=cfg.progress,
                            session_minutes=cfg.session_minutes)
    fields = ["loss", "grad_norm", "bce"] + ([] if teacher is not None else ["kl"])
    t0 = time.perf_counter()
    res = BudgetedLoop(out, settings).run(cfg.method, list(net.parameters()), net, loss_fn, cfg.minutes * 60,
                                          cfg.step_cap(len(train_ds)), cfg.lr, fields, model_cfg, on_val=on_val,
                                          optimizer=torch.optim.Adam)
    if res.paused:
        val_log.close()
        return None
    final = res.ema.module.eval()
    on_val(final, res.step, res.elapsed_s)
    val_log.close()
    meta = {"method": cfg.method, "command": command or " ".join(sys.argv), "train_windows": len(train_ds),
            "val_windows_used": int(nv), "steps": res.step, "wall_s": res.elapsed_s, "batch": cfg.batch,
            "session_wall_s": time.perf_counter() - t0, "torch_threads": torch.get_num_threads(),
            "params": final.num_parameters(), "teacher": cfg.teacher or None, "train_config": asdict(cfg),
            "val": scores}
    if cfg.init:  # where the fine-tune started: that run's own record
        meta["init"] = {"weights": cfg.init, **{k: init_meta[k] for k in ("command", "steps", "wall_s", "val", "init")
                                                 if k in init_meta}}
    if cfg.method == "so-scope" and val_roll is not None:
        fc = rollout_forecast(final, val_roll, cfg.bf16, torch.Generator().manual_seed(cfg.seed))
        meta["entropy_table"] = fit_entropy_table(fc.numpy(), val_roll["truth"].numpy()).round(5).tolist()
    path = save_network(final, out / export_name(cfg.method), meta)
    write_json({"done": True, **meta}, out / "summary.json")
    print(f"[{cfg.method}] exported {path}: " + json.dumps(scores), flush=True)
    return path
