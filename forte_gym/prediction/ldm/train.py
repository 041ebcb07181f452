"""Training of the LDM predictor: the autoencoder, then (with a residual parameterization)
the motion prior and the residual statistics, then the denoiser, then (optionally)
progressive distillation of the sampler (Salimans & Ho 2022).

Every stage runs for a wall-clock budget (or a step cap), logs CSV rows, checkpoints its full
state (model, EMA, optimizer, RNG, elapsed time) as safetensors + JSON every
``ckpt_every_s`` seconds and at its end, and resumes from that state. The exported predictor
is ``<out>/ldm_ogm.safetensors`` + ``<out>/ldm_ogm.json`` (EMA weights, float32).

This module holds the configuration and the :class:`Trainer` (the stages and the budgeted
loop); its parts live beside it: ``loop.py`` (the budgeted loop, shared with the SCOPE
family's trainer), ``ema.py`` (EMA), ``logs.py`` (CSV logs, progress bar),
``optim.py`` (learning-rate schedule, optimizer state), ``train_state.py`` (resumable
state), ``evaluate.py`` (validation scores, residual scale) and ``distill.py``
(the distillation loss).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .checkpoint import load_model, load_tensors, read_config, save_model, write_json
from .config import LDMConfig, OccupancyLoss, ldm_config_from_dict
from .data import get_batch, mirror_batch
from .distill import distillation_loss
from .ema import EMA
from .evaluate import forecast_iou, forecast_scores, reconstruction_iou, residual_scale
from .logs import CSVLog
from .loop import BudgetedLoop, LoopSettings
from .model import LatentDiffusionOGM
from .selection import DEFAULT_SELECT_METRIC, selection_score
from .train_state import load_train_state, save_train_state

__all__ = [
    "EMA", "STAGES", "CSVLog", "TrainConfig", "Trainer", "distillation_loss", "forecast_iou", "forecast_scores",
    "load_train_state", "reconstruction_iou", "residual_scale", "resolve_device", "save_train_state",
]

STAGES = ("ae", "prior", "ldm", "distill", "done")


@dataclass(frozen=True)
class TrainConfig:
    """Budgets (minutes of wall clock), batch sizes and optimizer settings of ``train-ldm``."""

    out: str = "runs/ldm"
    seed: int = 0
    device: str = "auto"  # "auto" = cuda when available, else cpu
    ae_minutes: float = 10.0  # wall-clock budget of the autoencoder stage
    prior_minutes: float = 10.0  # wall-clock budget of the motion prior (diffusion.residual == "prior")
    ldm_minutes: float = 30.0  # wall-clock budget of the denoiser stage
    distill_minutes: float = 0.0  # total wall clock of all distillation rounds (0 = skip)
    ae_max_steps: int = 0  # 0 = no step cap (budget only)
    prior_max_steps: int = 0
    ldm_max_steps: int = 0
    distill_max_steps: int = 0  # per round
    ae_batch: int = 64  # frames per AE step
    ldm_batch: int = 32  # windows per denoiser step
    ae_lr: float = 1e-3
    prior_lr: float = 1e-3
    ldm_lr: float = 1e-3
    # take E/D and the latent statistics from these LDM weights and skip the autoencoder stage
    # (new runs only; e.g. the shipped weights, whose autoencoder keeps 99.9 % of occupied cells)
    init_autoencoder: str = ""
    # stop this invocation after so many minutes (or steps) of training, checkpointing the stage
    # where it stands; run the same command again to continue (0 = no limit). The stage budgets
    # stay those of the whole run, so a paused run ends exactly where an uninterrupted one would.
    session_minutes: float = 0.0
    session_max_steps: int = 0
    distill_lr: float = 2e-4
    warmup_steps: int = 200
    weight_decay: float = 0.0
    ema_decay: float = 0.999
    grad_clip: float = 1.0
    mirror_aug: bool = True  # left-right mirror augmentation of whole windows
    bf16: bool = False  # bfloat16 autocast for the networks (CPU with AMX, or CUDA)
    teacher_steps: int = 8  # distillation: DDIM steps of the first teacher
    distill_rounds: int = 2  # distillation: each round halves the sampler steps
    # a new run that only distils these finished LDM weights (the teacher, at teacher_steps
    # DDIM steps, or at the weights' own sample_steps when teacher_steps is 0): it starts at the distillation stage,
    # carries the weights' training wall clock into its meta, and ships the student
    distill_from: str = ""
    val_windows: int = 256
    val_every_s: float = 120.0
    ckpt_every_s: float = 120.0
    log_every: int = 20
    progress: bool = True
    # which validated snapshot of the denoiser stage is shipped (``selection.py``): the best by
    # this metric of the validation rows (default: new-cell F1 at threshold 0.2, k = 5), or
    # "final" (the last EMA)
    select_metric: str = DEFAULT_SELECT_METRIC
    # what the windows are (e.g. "data/ogm|forward", as train-ldm writes it): a run continued on
    # other data (another dataset or grid) drops the checkpoint selection made on the former
    # validation windows, whose scores are not comparable ("": not recorded, nothing dropped)
    data: str = ""
    # the decoded-x0 occupancy term of the denoiser stage (``OccupancyLoss``; 0 = off, the
    # paper's v-MSE alone). Training-only, so it may change when a run is continued
    # (``--resume-from``): e.g. fine-tuning the shipped denoiser with it.
    occupancy_weight: float = OccupancyLoss.weight
    occupancy_new_weight: float = OccupancyLoss.new_weight
    occupancy_frames: int = OccupancyLoss.frames



# ------------------------------------------------------------------------------------------
# small utilities


def _grid_dict(grid: Any) -> dict[str, Any] | None:
    """A window source's GridSpec as a dict for the weights' meta (None when it has none)."""
    return dataclasses.asdict(grid) if dataclasses.is_dataclass(grid) else None


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)



def autocast(device: torch.device, enabled: bool):
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=enabled)



# ------------------------------------------------------------------------------------------
# the trainer


class Trainer:
    """Runs the stages ae -> ldm -> distill -> done, resuming from ``<out>/state.json``."""

    def __init__(self, cfg: TrainConfig, model_cfg: LDMConfig, train_ds: Any, val_ds: Any, command: str = "") -> None:
        self.cfg, self.train_ds, self.val_ds = cfg, train_ds, val_ds
        self.out = Path(cfg.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.device = resolve_device(cfg.device)
        self.command = command or " ".join(sys.argv)
        torch.manual_seed(cfg.seed)
        self.state_path = self.out / "state.json"
        if self.state_path.is_file():
            self.state = json.loads(self.state_path.read_text())
            model_cfg = ldm_config_from_dict(self.state["model_config"])
            if cfg.data and self.state.get("data") != cfg.data:
                if self.state.pop("selected", None) is not None:
                    print(f"[train-ldm] {self.out}: continued on other data ({self.state.get('data')} -> {cfg.data}); "
                          "the checkpoint selection made on the former validation windows is dropped", flush=True)
                self.state["data"] = cfg.data
            if self.command != self.state.get("command") and self.command not in self.state.get("continued_by", []):
                # a continued run (e.g. a fine-tune from --resume-from) keeps the commands that made it
                self.state.setdefault("continued_by", []).append(self.command)
        elif cfg.distill_from:
            model_cfg = self._start_from_teacher(Path(cfg.distill_from))
        else:
            self.state = {"stage": "ae", "model_config": model_cfg.to_dict(), "wall_s": {}, "command": self.command,
                          "data": cfg.data}
        self.model_cfg = model_cfg
        self.model = LatentDiffusionOGM(model_cfg).to(self.device)
        if self.state["stage"] == "ae" and cfg.init_autoencoder:
            self._init_autoencoder(Path(cfg.init_autoencoder))
        rs = np.random.default_rng(cfg.seed + 12345)
        nv = min(cfg.val_windows, len(val_ds))
        self.val_idx = np.sort(rs.choice(len(val_ds), nv, replace=False)) if nv else np.zeros(0, np.int64)
        self.paused = False
        self.last_val_row: dict[str, Any] | None = None  # the latest validation row (checkpoint selection)
        self.loop = BudgetedLoop(self.out, LoopSettings(
            seed=cfg.seed, warmup_steps=cfg.warmup_steps, weight_decay=cfg.weight_decay, ema_decay=cfg.ema_decay,
            grad_clip=cfg.grad_clip, log_every=cfg.log_every, val_every_s=cfg.val_every_s,
            ckpt_every_s=cfg.ckpt_every_s, progress=cfg.progress, session_minutes=cfg.session_minutes,
            session_max_steps=cfg.session_max_steps))

    def _start_from_teacher(self, path: Path) -> LDMConfig:
        """The state of a run that distils the finished weights at ``path``: the stage is
        "distill", the teacher is a copy of the weights in the run folder, and the wall clock and
        steps that made them carry over (the student's meta then counts every stage)."""
        src_cfg, src_meta = read_config(path)
        teacher_steps = self.cfg.teacher_steps if self.cfg.teacher_steps > 0 else src_cfg.diffusion.sample_steps
        self.state = {
            "stage": "distill", "model_config": src_cfg.to_dict(), "command": self.command, "data": self.cfg.data,
            "wall_s": {k: float(v) for k, v in (src_meta.get("wall_s") or {}).items()},
            "steps": dict(src_meta.get("steps") or {}), "ae_from": src_meta.get("ae_from"),
            "ae_val_reconstruction_iou": src_meta.get("ae_val_reconstruction_iou"),
            "ldm_val_iou_6_10": src_meta.get("ldm_val_iou_6_10"),
            "distill": {"round": 0, "teacher_steps": int(teacher_steps)},
            "distilled_from": {"weights": str(path), "teacher_steps": int(teacher_steps), "command": src_meta.get("command"),
                               "data": src_meta.get("data")},
        }
        teacher, _ = load_model(path)
        save_model(teacher, self.out / "ldm_teacher.safetensors", {**src_meta, "copied_from": str(path)})
        write_json(self.state, self.state_path)
        print(f"[distill] teacher {path} ({teacher_steps} DDIM steps); {self.cfg.distill_rounds} round(s) "
              f"of {self.cfg.distill_minutes / max(self.cfg.distill_rounds, 1):.0f} min", flush=True)
        return src_cfg

    # -- bookkeeping -----------------------------------------------------------------------
    def _save_state(self) -> None:
        self.state["model_config"] = self.model_cfg.to_dict()
        write_json(self.state, self.state_path)

    def _load_weights(self, name: str, autoencoder_only: bool = False) -> None:
        """Rebuild the model from ``<out>/<name>``; with ``autoencoder_only`` take only E/D (and
        the latent statistics) from it and the rest of the config from this run."""
        path = self.out / name
        cfg, _ = read_config(path)
        if autoencoder_only:
            cfg = dataclasses.replace(self.model_cfg, autoencoder=cfg.autoencoder, diffusion=dataclasses.replace(
                self.model_cfg.diffusion, latent_shift=cfg.diffusion.latent_shift, latent_scale=cfg.diffusion.latent_scale))
        self.model_cfg = cfg
        model = LatentDiffusionOGM(cfg).to(self.device)
        tensors = load_tensors(path)
        if autoencoder_only:
            ae = {k[len("autoencoder."):]: v for k, v in tensors.items() if k.startswith("autoencoder.")}
            model.autoencoder.load_state_dict(ae)
        else:
            model.load_state_dict(tensors)
        self.model = model

    def _init_autoencoder(self, path: Path) -> None:
        """Take E/D and the latent statistics from ``path`` (LDM weights) instead of training them."""
        src_cfg, src_meta = read_config(path)
        self._copy_parts(path, src_cfg, ("autoencoder",))
        rec = src_meta.get("ae_val_reconstruction_iou")
        self.state["ae_val_reconstruction_iou"] = rec
        self.state["ae_from"] = {"weights": str(path), "wall_s": src_meta.get("wall_s", {}).get("ae"),
                                 "steps": src_meta.get("steps", {}).get("ae")}
        self.state["wall_s"]["ae"] = 0.0
        save_model(self.model, self.out / "ae.safetensors", {"stage": "ae", "from": str(path), "val_reconstruction_iou": rec})
        self.state["stage"] = "prior"
        self._save_state()
        print(f"[ae] autoencoder and latent statistics taken from {path}", flush=True)

    def _copy_parts(self, path: Path, src_cfg: LDMConfig, parts: tuple[str, ...]) -> None:
        """Load the named sub-modules of ``self.model`` from ``path`` and the latent statistics
        (and, with "prior", the residual scale) into ``self.model_cfg``."""
        d = dict(latent_shift=src_cfg.diffusion.latent_shift, latent_scale=src_cfg.diffusion.latent_scale)
        if "prior" in parts:
            d["residual_scale"] = src_cfg.diffusion.residual_scale
        self.model_cfg = dataclasses.replace(self.model_cfg, autoencoder=src_cfg.autoencoder,
                                             diffusion=dataclasses.replace(self.model_cfg.diffusion, **d))
        model = LatentDiffusionOGM(self.model_cfg).to(self.device)
        tensors = load_tensors(path)
        for part in parts:
            module = getattr(model, part)
            if module is not None:
                module.load_state_dict({k[len(part) + 1:]: v for k, v in tensors.items() if k.startswith(part + ".")})
        self.model = model

    def _extend_finished_denoiser(self) -> None:
        """A finished run started again with a larger denoiser budget continues the denoiser
        from its checkpoint (the cosine LR schedule is that of the new, longer budget)."""
        cfg, st = self.cfg, self.state
        if st["stage"] != "done" or "ldm" not in st.get("wall_s", {}):
            return
        more_time = cfg.ldm_max_steps <= 0 and cfg.ldm_minutes * 60 > st["wall_s"]["ldm"] + 1.0
        more_steps = cfg.ldm_max_steps > st.get("steps", {}).get("ldm", 0)
        if (more_time or more_steps) and (self.out / "ldm_train.safetensors").is_file():
            print(f"[ldm] continuing the finished denoiser ({st['wall_s']['ldm'] / 60:.1f} min, "
                  f"{st['steps']['ldm']} steps done)", flush=True)
            st["stage"] = "ldm"
            st.pop("distill", None)
            self._save_state()

    def run(self) -> Path | None:
        """Run the remaining stages; returns the exported weights, or None when the session
        limit paused the run (run again to continue)."""
        t0 = time.perf_counter()
        self._extend_finished_denoiser()
        if self.state["stage"] == "ae":
            self.train_autoencoder()
        if self.paused:
            return None
        if self.state["stage"] == "prior":
            self._load_weights("ae.safetensors", autoencoder_only=True)
            self.train_prior()
        if self.paused:
            return None
        if self.state["stage"] == "ldm":
            if (self.out / "prior.safetensors").is_file():
                path = self.out / "prior.safetensors"
                self._copy_parts(path, read_config(path)[0], ("autoencoder", "prior"))
            else:  # a run folder from before the prior stage existed
                self._load_weights("ae.safetensors", autoencoder_only=True)
            self.train_denoiser()
        if self.paused:
            return None
        if self.state["stage"] == "distill":
            self._load_weights("ldm_teacher.safetensors")
            self.distill()
        self._load_weights("ldm_ogm.safetensors")
        self.state["session_wall_s"] = time.perf_counter() - t0
        self._save_state()
        return self.out / "ldm_ogm.safetensors"

    def _train_loop(
        self, stage: str, params: list[nn.Parameter], module: nn.Module, loss_fn, budget_s: float,
        max_steps: int, lr: float, log_fields: list[str], on_val=None, extra_info: dict | None = None,
    ) -> EMA:
        """One stage on the shared budgeted loop (``loop.py``); records its wall clock and steps."""
        res = self.loop.run(stage, params, module, loss_fn, budget_s, max_steps, lr, log_fields, self.model_cfg,
                            on_val=on_val, extra_info=extra_info)
        if res.paused:
            self.paused = True
            self.state.setdefault("paused_at", {})[stage] = {"step": res.step, "elapsed_s": res.elapsed_s}
            self._save_state()
            return res.ema
        self.state["wall_s"][stage] = res.elapsed_s
        self.state.setdefault("steps", {})[stage] = res.step
        return res.ema

    def _batch(self, np_rng: np.random.Generator, n: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
        idx = np.sort(np_rng.integers(0, len(self.train_ds), n))
        b = get_batch(self.train_ds, idx)
        if self.cfg.mirror_aug:
            b = mirror_batch(b, torch.rand(n, generator=gen) < 0.5)
        return {k: v.to(self.device, non_blocking=True) for k, v in b.items()}

    # -- stage 1: autoencoder --------------------------------------------------------------
    def train_autoencoder(self) -> None:
        cfg, ae = self.cfg, self.model.autoencoder
        n_win = max(1, cfg.ae_batch // 4)
        bf16 = cfg.bf16

        def loss_fn(np_rng, gen):
            b = self._batch(np_rng, n_win, gen)
            frames = torch.cat([b["past_ogm"], b["future_ogm"]], 1)  # (n, 2 tau, H, W)
            n, t2, h, w = frames.shape
            pick = torch.randint(0, t2, (n, 4), generator=gen).to(self.device)
            x = torch.gather(frames, 1, pick[:, :, None, None].expand(n, 4, h, w)).reshape(n * 4, 1, h, w)
            with autocast(self.device, bf16):
                loss, stats = ae.loss(x, gen)
            return loss, stats

        ema = self._train_loop("ae", list(ae.parameters()), ae, loss_fn, cfg.ae_minutes * 60, cfg.ae_max_steps,
                               cfg.ae_lr, ["loss", "grad_norm", "rec", "kl", "iou"])
        if self.paused:
            return
        self.model.autoencoder.load_state_dict(ema.module.state_dict())
        self.model.eval()
        # latent statistics -> diffusion latent_shift / latent_scale (unit variance latents)
        rs = np.random.default_rng(cfg.seed)
        idx = np.sort(rs.choice(len(self.train_ds), min(256, len(self.train_ds)), replace=False))
        zs = []
        with torch.no_grad():
            for lo in range(0, len(idx), 32):
                b = get_batch(self.train_ds, idx[lo : lo + 32])
                o = b["future_ogm"].to(self.device)
                zs.append(self.model.autoencoder.encode(o.reshape(-1, 1, *o.shape[2:])).mode().flatten().cpu())
        z = torch.cat(zs)
        shift, scale = float(z.mean()), float(1.0 / z.std().clamp_min(1e-6))
        d = dataclasses.replace(self.model_cfg.diffusion, latent_shift=shift, latent_scale=scale)
        self.model_cfg = dataclasses.replace(self.model_cfg, diffusion=d)
        self.model.cfg = self.model_cfg
        rec_iou = reconstruction_iou(self.model, self.val_ds, self.val_idx, self.device) if len(self.val_idx) else float("nan")
        print(f"[ae] val reconstruction IoU {rec_iou:.4f}; latent shift {shift:.4f} scale {scale:.4f}", flush=True)
        self.state["ae_val_reconstruction_iou"] = rec_iou
        save_model(self.model, self.out / "ae.safetensors", {"stage": "ae", "val_reconstruction_iou": rec_iou})
        self.state["stage"] = "prior"
        self._save_state()

    # -- stage 2: motion prior and residual statistics -------------------------------------
    def train_prior(self) -> None:
        """Train the motion prior (``diffusion.residual == "prior"``), then set
        ``diffusion.residual_scale`` so that the denoiser's residual target has unit variance."""
        cfg, model = self.cfg, self.model
        residual = self.model_cfg.diffusion.residual
        self._freeze_ae(model)
        if residual == "prior":
            prior = model.prior

            def loss_fn(np_rng, gen):
                b = self._batch(np_rng, cfg.ldm_batch, gen)
                with autocast(self.device, cfg.bf16):
                    return prior.loss(b["past_ogm"], b["static_map"], b["future_ogm"])

            ema = self._train_loop("prior", list(prior.parameters()), prior, loss_fn, cfg.prior_minutes * 60,
                                   cfg.prior_max_steps, cfg.prior_lr, ["loss", "grad_norm", "new_recall"])
            if self.paused:
                return
            prior.load_state_dict(ema.module.state_dict())
            model.eval()
        if residual != "none":
            scale = residual_scale(model, self.train_ds, cfg.seed)
            self.model_cfg = dataclasses.replace(
                self.model_cfg, diffusion=dataclasses.replace(self.model_cfg.diffusion, residual_scale=scale))
            model.cfg = self.model_cfg
            print(f"[prior] residual base {residual!r}: residual scale {scale:.4f}", flush=True)
        save_model(model, self.out / "prior.safetensors", {"stage": "prior"})
        self.state["stage"] = "ldm"
        self._save_state()

    # -- stage 3: denoiser -----------------------------------------------------------------
    def _val_callback(self, tag: str):
        tau = self.model_cfg.tau
        motion = [f"{m}@{t}_{k}" for t in ("0.5", "0.2") for m in ("new_recall", "new_precision", "change_iou") for k in (1, 5, 10)]
        log = CSVLog(self.out / "val_log.csv", ["stage", "step", "elapsed_s", "num_steps", "iou_mean", "iou_6_10",
                                                "copy_last_6_10", *[f"iou_{k + 1}" for k in range(tau)], *motion])
        n_val = min(64, len(self.val_idx))

        def on_val(net: LatentDiffusionOGM, step: int, elapsed: float, num_steps: int | None = None) -> float:
            if n_val == 0:
                return float("nan")
            r = forecast_scores(net, self.val_ds, self.val_idx[:n_val], self.device, 4, num_steps)
            iou, copy_iou = r["iou"], r["copy_iou"]
            row = {"stage": tag, "step": step, "elapsed_s": elapsed, "num_steps": num_steps or net.cfg.diffusion.sample_steps,
                   "iou_mean": float(iou.mean()), "iou_6_10": float(iou[5:].mean()), "copy_last_6_10": float(copy_iou[5:].mean())}
            row.update({f"iou_{k + 1}": float(v) for k, v in enumerate(iou)})
            for name in motion:
                key, k = name.rsplit("_", 1)
                metric, t = key.split("@")
                if int(k) <= tau:
                    row[name] = float(r[f"{metric}@{t}"][int(k) - 1])
            log.write(row)
            self.last_val_row = row
            print(f"[{tag}] val step {step}: IoU 6-10 {row['iou_6_10']:.3f} (copy-last {row['copy_last_6_10']:.3f}); "
                  f"new recall@0.2 k=1/5/10 " + " / ".join(f"{row.get(f'new_recall@0.2_{k}', float('nan')):.3f}" for k in (1, 5, 10))
                  + "; new precision@0.2 " + " / ".join(f"{row.get(f'new_precision@0.2_{k}', float('nan')):.3f}" for k in (1, 5, 10)),
                  flush=True)
            return float(iou[5:].mean())

        return on_val

    def _freeze_ae(self, model: LatentDiffusionOGM) -> None:
        for p in model.autoencoder.parameters():
            p.requires_grad_(False)
        model.autoencoder.eval()

    def train_denoiser(self) -> None:
        cfg, model = self.cfg, self.model
        self._freeze_ae(model)
        if model.prior is not None:  # trained in its own stage; the denoiser learns what it misses
            for p in model.prior.parameters():
                p.requires_grad_(False)
            model.prior.eval()
        params = list(model.conditioner.parameters()) + list(model.denoiser.parameters())

        occupancy = OccupancyLoss(cfg.occupancy_weight, cfg.occupancy_new_weight, cfg.occupancy_frames)
        if occupancy.weight > 0:  # from which denoiser step on it trained (once per setting, not per resumption)
            entry = {**dataclasses.asdict(occupancy), "from_step": int(self.state.get("steps", {}).get("ldm", 0))}
            records = self.state.setdefault("occupancy_loss", [])
            if not records or records[-1] != entry:
                records.append(entry)
                self._save_state()

        def loss_fn(np_rng, gen):
            b = self._batch(np_rng, cfg.ldm_batch, gen)
            with torch.no_grad():
                z0 = model.encode_latents(b["future_ogm"])
            with autocast(self.device, cfg.bf16):
                loss = model.diffusion_loss(b["past_ogm"], b["static_map"], b["future_ogm"], generator=gen, z0=z0,
                                            occupancy=occupancy)
            return loss, {}

        on_val = self._val_callback("ldm")

        def validate_and_keep(m, s, e):
            out = on_val(m, s, e)
            self._keep_best(m, s)
            return out

        ema = self._train_loop("ldm", params, model, loss_fn, cfg.ldm_minutes * 60, cfg.ldm_max_steps,
                               cfg.ldm_lr, ["loss", "grad_norm"], on_val=validate_and_keep)
        if self.paused:
            return
        final = ema.module.eval()
        score = on_val(final, self.state["steps"]["ldm"], self.state["wall_s"]["ldm"])
        self._keep_best(final, self.state["steps"]["ldm"])
        best = self.state.get("selected")
        if best is not None and best["step"] != self.state["steps"]["ldm"]:  # an earlier snapshot won
            final.load_state_dict(load_tensors(self.out / "ldm_best.safetensors"))
            score = best["iou_6_10"]
            print(f"[ldm] shipping the snapshot of step {best['step']} ({cfg.select_metric} {best['score']:.4f})", flush=True)
        self.state["ldm_val_iou_6_10"] = score
        meta = self._meta(final, "ldm")
        save_model(final, self.out / "ldm_teacher.safetensors", meta)
        save_model(final, self.out / "ldm_ogm.safetensors", meta)
        self.state["stage"] = "distill" if cfg.distill_minutes > 0 and cfg.distill_rounds > 0 else "done"
        self._save_state()

    def _keep_best(self, model: LatentDiffusionOGM, step: int) -> None:
        """Keep the snapshot of ``model`` at ``<out>/ldm_best.safetensors`` when its last
        validation row is at least as good as the best so far under ``TrainConfig.select_metric``
        (on a tie the later, longer-trained snapshot wins; a nan score never does)."""
        metric = self.cfg.select_metric
        row = self.last_val_row
        if metric == "final" or row is None:
            return
        score = selection_score(row, metric)
        best = self.state.get("selected")
        if score != score or (best is not None and score < best["score"]):  # nan, or worse
            return
        save_model(model, self.out / "ldm_best.safetensors", {**self._meta(model, "ldm"), "selected_step": int(step)})
        self.state["selected"] = {"metric": metric, "score": float(score), "step": int(step),
                                  "iou_6_10": float(row.get("iou_6_10", float("nan")))}
        self._save_state()

    # -- stage 4: progressive distillation -------------------------------------------------
    def distill(self) -> None:
        """Progressive distillation (Salimans & Ho 2022, Alg. 2): each round trains a student to
        match two DDIM steps of its teacher in one, halving the sampler steps."""
        cfg = self.cfg
        rounds = self.state.setdefault("distill", {"round": 0, "teacher_steps": cfg.teacher_steps})
        budget = cfg.distill_minutes * 60 / cfg.distill_rounds
        on_val = self._val_callback("distill")
        while rounds["round"] < cfg.distill_rounds:
            n_teacher = int(rounds["teacher_steps"])
            if n_teacher < 2:
                break
            teacher = self.model.eval()
            student = copy.deepcopy(teacher)
            self._freeze_ae(student)
            for p in teacher.parameters():
                p.requires_grad_(False)
            params = list(student.conditioner.parameters()) + list(student.denoiser.parameters())
            stage = f"distill{rounds['round']}"

            def loss_fn(np_rng, gen, teacher=teacher, student=student, n_teacher=n_teacher):
                b = self._batch(np_rng, cfg.ldm_batch, gen)
                with torch.no_grad():
                    z0 = teacher.encode_latents(b["future_ogm"])
                with autocast(self.device, cfg.bf16):
                    return distillation_loss(teacher, student, b["past_ogm"], b["static_map"], z0, n_teacher, gen), {}

            self.model = student

            def val_student(net, step, elapsed, n=n_teacher // 2):
                return on_val(net, step, elapsed, n)

            ema = self._train_loop(stage, params, student, loss_fn, budget, cfg.distill_max_steps, cfg.distill_lr,
                                   ["loss", "grad_norm"], on_val=val_student, extra_info={"teacher_steps": n_teacher})
            if self.paused:
                self.model = teacher
                return
            d = dataclasses.replace(self.model_cfg.diffusion, sample_steps=n_teacher // 2)
            self.model_cfg = dataclasses.replace(self.model_cfg, diffusion=d)
            final = ema.module.eval()
            final.cfg = self.model_cfg
            on_val(final, self.state["steps"][stage], self.state["wall_s"][stage], n_teacher // 2)
            save_model(final, self.out / "ldm_ogm.safetensors", self._meta(final, stage))
            save_model(final, self.out / "ldm_teacher.safetensors", self._meta(final, stage))
            self.model = final
            rounds["round"] += 1
            rounds["teacher_steps"] = n_teacher // 2
            self._save_state()
        self.state["stage"] = "done"
        self._save_state()

    def _meta(self, model: LatentDiffusionOGM, stage: str) -> dict[str, Any]:
        return {
            "stage": stage,
            "command": self.state.get("command", self.command),
            "train_windows": len(self.train_ds),
            "val_windows_used": int(len(self.val_idx)),
            "wall_s": dict(self.state["wall_s"]),
            "ae_from": self.state.get("ae_from"),
            # total training wall clock of these weights, every stage, including an autoencoder
            # taken over with --init-autoencoder
            "total_train_s": float(sum(self.state["wall_s"].values()) + ((self.state.get("ae_from") or {}).get("wall_s") or 0.0)),
            "device": str(self.device),
            "torch_threads": torch.get_num_threads(),
            "steps": dict(self.state.get("steps", {})),
            "ae_val_reconstruction_iou": self.state.get("ae_val_reconstruction_iou"),
            "ldm_val_iou_6_10": self.state.get("ldm_val_iou_6_10"),
            "selected": self.state.get("selected"),
            "params": model.num_parameters(),
            "latent_shape": list(model.latent_shape),
            # the grid of the training windows (OGMWindowDataset.grid; None for other window sources)
            "train_grid": _grid_dict(getattr(self.train_ds, "grid", None)),
            "seed": self.cfg.seed,
            "distilled_from": self.state.get("distilled_from"),
            "continued_by": self.state.get("continued_by"),
            "occupancy_loss": self.state.get("occupancy_loss"),
        }

