"""The budgeted training loop every trainer of the project shares (the LDM stages, the SCOPE
family): an optimizer, warm-up + cosine-by-elapsed-time (or held) learning rate, EMA, CSV rows, a
progress bar, a validation callback and resumable checkpoints (``train_state.py``), for a
wall-clock budget or a step cap, pausable at a session limit.
"""
from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .ema import EMA
from .logs import CSVLog, progress_bar
from .optim import lr_at
from .train_state import load_train_state, save_train_state

LossFn = Callable[[np.random.Generator, torch.Generator], tuple[torch.Tensor, dict[str, float]]]


@dataclass(frozen=True)
class LoopSettings:
    """What a budgeted loop needs besides the stage itself (times in s)."""

    seed: int = 0
    warmup_steps: int = 200
    weight_decay: float = 0.0
    ema_decay: float = 0.999  # 0: the exported weights are the trained ones (no average)
    lr_schedule: str = "cosine"  # or "constant" (optim.LR_SCHEDULES)
    grad_clip: float = 1.0  # max gradient norm (<= 0: no clipping, the norm is still logged)
    log_every: int = 20
    val_every_s: float = 120.0
    ckpt_every_s: float = 120.0
    progress: bool = True
    session_minutes: float = 0.0  # pause after this many minutes of this invocation (0 = no limit)
    session_max_steps: int = 0  # pause after this many steps of this invocation (0 = no limit)


@dataclass
class LoopResult:
    """The EMA of the trained module, the steps and seconds done, and whether the session limit paused it."""

    ema: EMA
    step: int
    elapsed_s: float
    paused: bool


class BudgetedLoop:
    """Runs stages in ``out``; one object per invocation so the session limit spans all its stages."""

    def __init__(self, out: Path, settings: LoopSettings) -> None:
        self.out, self.settings = Path(out), settings
        self._session_start = time.perf_counter()
        self._session_steps = 0

    def session_over(self) -> bool:
        s = self.settings
        if s.session_max_steps > 0 and self._session_steps >= s.session_max_steps:
            return True
        return s.session_minutes > 0 and time.perf_counter() - self._session_start > s.session_minutes * 60

    def run(
        self, stage: str, params: list[nn.Parameter], module: nn.Module, loss_fn: LossFn, budget_s: float,
        max_steps: int, lr: float, log_fields: list[str], model_cfg: Any, on_val: Callable | None = None,
        extra_info: dict | None = None, optimizer: Callable[..., torch.optim.Optimizer] = torch.optim.AdamW,
    ) -> LoopResult:
        """Train ``module`` (its ``params``) on ``loss_fn(np_rng, torch_gen) -> (loss, stats)`` until
        ``budget_s`` seconds or ``max_steps`` steps (whichever is given; resumes from
        ``<out>/<stage>_train.safetensors``). ``model_cfg`` (with ``to_dict()``) goes into the
        checkpoint; ``on_val(ema_module, step, elapsed)`` runs every ``val_every_s``."""
        cfg = self.settings
        opt = optimizer(params, lr=lr, weight_decay=cfg.weight_decay)
        ema = EMA(module, cfg.ema_decay)
        gen = torch.Generator().manual_seed(cfg.seed + zlib.crc32(stage.encode()) % 100_000)
        np_rng = np.random.default_rng([cfg.seed, zlib.crc32(stage.encode())])
        ckpt = self.out / f"{stage}_train.safetensors"
        info = {"step": 0, "elapsed_s": 0.0}
        if ckpt.is_file():
            info = load_train_state(ckpt, module, ema, opt, gen, np_rng)
            print(f"[{stage}] resumed at step {info['step']} ({info['elapsed_s']:.0f}s done)", flush=True)
        log = CSVLog(self.out / f"{stage}_log.csv", ["step", "elapsed_s", "lr", *log_fields])
        step, elapsed = int(info["step"]), float(info["elapsed_s"])
        bar = progress_bar(budget_s, stage, cfg.progress)
        bar.update(round(min(elapsed, budget_s)))
        last_ckpt = last_val = time.perf_counter()
        start = time.perf_counter() - elapsed
        clip = cfg.grad_clip if cfg.grad_clip > 0 else float("inf")
        paused = False
        module.train()
        while elapsed < budget_s and (max_steps <= 0 or step < max_steps):
            if self.session_over():
                paused = True
                break
            # with a step cap the schedule follows the steps, so a resumed run is bit-for-bit
            frac = step / max_steps if max_steps > 0 else elapsed / budget_s
            cur_lr = lr_at(step, frac, lr, cfg.warmup_steps, schedule=cfg.lr_schedule)
            for grp in opt.param_groups:
                grp["lr"] = cur_lr
            loss, stats = loss_fn(np_rng, gen)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            gn = torch.nn.utils.clip_grad_norm_(params, clip)
            opt.step()
            ema.update(module, step)
            step += 1
            self._session_steps += 1
            now = time.perf_counter()
            new_elapsed = now - start
            bar.update(round(min(new_elapsed, budget_s)) - bar.n)
            elapsed = new_elapsed
            if step % cfg.log_every == 0 or step == 1:
                row = {"step": step, "elapsed_s": elapsed, "lr": cur_lr, "loss": float(loss.detach()), "grad_norm": float(gn), **stats}
                log.write(row)
                bar.set_postfix(loss=f"{float(loss.detach()):.4g}")
            if on_val is not None and now - last_val > cfg.val_every_s:
                on_val(ema.module, step, elapsed)
                module.train()
                last_val = time.perf_counter()
            if now - last_ckpt > cfg.ckpt_every_s:
                save_train_state(ckpt, module, ema, opt, gen, np_rng, {"step": step, "elapsed_s": elapsed, **(extra_info or {})}, model_cfg)
                last_ckpt = time.perf_counter()
        bar.close()
        save_train_state(ckpt, module, ema, opt, gen, np_rng, {"step": step, "elapsed_s": elapsed, **(extra_info or {})}, model_cfg)
        log.close()
        if paused:
            print(f"[{stage}] session limit reached at step {step} ({elapsed:.0f}s of {budget_s:.0f}s); "
                  "run the same command again to continue", flush=True)
        return LoopResult(ema=ema, step=step, elapsed_s=elapsed, paused=paused)
