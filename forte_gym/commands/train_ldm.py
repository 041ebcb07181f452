"""``forte-gym train-ldm``: train FORTE's LDM predictor (autoencoder, then denoiser, then
optionally progressive distillation) on a dataset in the OGM-Turtlebot2 layout.

Stages run for wall-clock budgets (``--ae-minutes``, ``--ldm-minutes``, ``--distill-minutes``)
so a run's length does not depend on the dataset size; each logs CSV rows
(``<out>/{ae,ldm,distill*}_log.csv``, ``val_log.csv``), checkpoints its full state as
safetensors + JSON every ``--ckpt-every`` seconds, and the run resumes where it stopped when
started again with the same ``--out``. The result is ``<out>/ldm_ogm.safetensors`` + ``.json``;
pass it to the predictor (``LDMPredictor(weights=...)``) or copy both files into
``forte_gym/assets/`` to make them the shipped default.

Example (the shipped weights)::

    forte-gym collect --out data/ogm
    forte-gym train-ldm --data data/ogm --out runs/ldm --ae-minutes 10 --ldm-minutes 35

The VDT baseline is the same command with ``--denoiser vdt``; with ``--init-autoencoder
forte_gym/assets/ldm_ogm.safetensors`` it diffuses in FORTE's latent space and only the
conditioner and the transformer are trained; copy the result to
``forte_gym/assets/vdt_ogm.safetensors`` (+ ``.json``) for the ``vdt`` predictor.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forte_gym.prediction.ldm.config import RESIDUAL_BASES
    from forte_gym.prediction.ldm.train import TrainConfig

    d = TrainConfig()
    p.add_argument("--data", required=True,
                   help="dataset root (OGM-Turtlebot2 layout, e.g. from `forte-gym collect`), or several, comma-separated "
                        "(e.g. datasets collected in different crowd settings), trained on as one")
    p.add_argument("--out", default=d.out, help="run folder (logs, checkpoints, final weights); resumes if it has state.json")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--device", default=d.device, help="auto | cpu | cuda | cuda:N")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = torch default)")
    p.add_argument("--ae-minutes", type=float, default=d.ae_minutes, help="wall-clock budget of the autoencoder stage")
    p.add_argument("--prior-minutes", type=float, default=d.prior_minutes,
                   help="wall-clock budget of the motion prior (with --residual prior)")
    p.add_argument("--residual", choices=RESIDUAL_BASES, default=None,
                   help="what the denoiser generates: the future latents (none, the paper) or their residual over "
                        "the last OGM's latent (last), the motion prior's forecast (prior), cv-flow's (cvflow) or cv-track's (cvtrack); new runs only")
    p.add_argument("--denoiser", choices=("unet", "vdt"), default=None,
                   help="the network that predicts v: FORTE's U-Net (unet, the default) or the VDT baseline's "
                        "diffusion transformer (vdt; its sizes are the config's \"vdt\" section, see --model-config); "
                        "new runs only")
    p.add_argument("--init-autoencoder", default="",
                   help="take E/D and latent statistics from these LDM weights (e.g. forte_gym/assets/ldm_ogm.safetensors) "
                        "and skip the autoencoder stage; new runs only")
    p.add_argument("--session-minutes", type=float, default=0.0,
                   help="pause after this many minutes of this invocation (checkpointed; the same command continues)")
    p.add_argument("--resume-from", default="",
                   help="a committed training state folder (e.g. forte_gym/assets/ldm_train_state) copied into a new "
                        "--out; with a larger --ldm-minutes the finished denoiser continues training")
    p.add_argument("--ldm-minutes", type=float, default=d.ldm_minutes, help="wall-clock budget of the denoiser stage")
    p.add_argument("--distill-minutes", type=float, default=d.distill_minutes,
                   help="total budget of progressive distillation (0 = skip)")
    p.add_argument("--distill-rounds", type=int, default=d.distill_rounds, help="each round halves the DDIM steps")
    p.add_argument("--teacher-steps", type=int, default=None,
                   help=f"DDIM steps of the first distillation teacher (default {d.teacher_steps}; with --distill-from "
                        "the weights' own sample_steps)")
    p.add_argument("--distill-from", default="",
                   help="a new run that only distils these finished LDM weights (e.g. forte_gym/assets/ldm_ogm.safetensors) "
                        "with --distill-minutes and --distill-rounds: each round trains a student that matches two DDIM "
                        "steps of its teacher in one; the result is the student")
    p.add_argument("--ae-max-steps", type=int, default=0)
    p.add_argument("--prior-max-steps", type=int, default=0)
    p.add_argument("--ldm-max-steps", type=int, default=0)
    p.add_argument("--ae-batch", type=int, default=d.ae_batch, help="frames per autoencoder step")
    p.add_argument("--ldm-batch", type=int, default=d.ldm_batch, help="windows per denoiser step")
    p.add_argument("--ae-lr", type=float, default=d.ae_lr)
    p.add_argument("--ldm-lr", type=float, default=d.ldm_lr)
    p.add_argument("--ema-decay", type=float, default=d.ema_decay)
    p.add_argument("--occupancy-weight", type=float, default=d.occupancy_weight,
                   help="weight of the decoded-x0 occupancy term beside the v-MSE (OccupancyLoss; 0 = off, the "
                        "paper's recipe); training-only, so it also applies to a run continued with --resume-from")
    p.add_argument("--occupancy-new-weight", type=float, default=d.occupancy_new_weight,
                   help="in that term, the BCE weight of cells that become occupied")
    p.add_argument("--occupancy-frames", type=int, default=d.occupancy_frames,
                   help="future steps decoded per window for that term")
    p.add_argument("--bf16", action="store_true", help="bfloat16 autocast (CPUs with AMX, or CUDA)")
    p.add_argument("--no-mirror", action="store_true", help="disable left-right mirror augmentation")
    p.add_argument("--window-stride", type=int, default=1, help="stride between training window starts")
    p.add_argument("--grid", choices=("forward", "wide"), default="forward",
                   help="the OGM grid of the windows: the paper's forward 64 x 64 grid, or the 96 x 96 wide grid "
                        "that also covers the sides and rear (ForteConfig.forecast_grid='wide'; the network is fully "
                        "convolutional, so --resume-from a forward-grid state fine-tunes the same weights on it)")
    p.add_argument("--val-windows", type=int, default=d.val_windows)
    p.add_argument("--val-every", type=float, default=d.val_every_s, help="seconds between validation forecasts")
    p.add_argument("--select-metric", default=d.select_metric,
                   help="which validated denoiser snapshot to ship: the best by this val_log.csv metric "
                        "('new_f1@0.2_5': new-cell F1 at threshold 0.2, k = 5; any column, e.g. iou_6_10) or 'final'")
    p.add_argument("--ckpt-every", type=float, default=d.ckpt_every_s, help="seconds between checkpoints")
    p.add_argument("--sample-steps", type=int, default=None, help="default DDIM steps written to the config")
    p.add_argument("--model-config", default=None, help="JSON file of LDMConfig overrides (new runs only)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars while packing the dataset cache and training (the CSV logs and "
                        "printed validation lines stay)")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from forte_gym.data.dataset import OGMWindowDataset
    from forte_gym.data.windows import ConcatWindows
    from forte_gym.prediction.ldm.config import LDMConfig, ldm_config_from_dict, with_denoiser
    from forte_gym.prediction.ldm.train import TrainConfig, Trainer
    from policies.forte import FORECAST_GRIDS

    if args.threads:
        torch.set_num_threads(args.threads)
    model_cfg = LDMConfig()
    if args.model_config:
        model_cfg = ldm_config_from_dict({**model_cfg.to_dict(), **json.loads(Path(args.model_config).read_text())})
    if args.denoiser:
        model_cfg = with_denoiser(model_cfg, args.denoiser)
    if args.residual:
        model_cfg = dataclasses.replace(model_cfg, diffusion=dataclasses.replace(model_cfg.diffusion, residual=args.residual))
    if args.sample_steps:
        model_cfg = dataclasses.replace(model_cfg, diffusion=dataclasses.replace(model_cfg.diffusion, sample_steps=args.sample_steps))
    cfg = TrainConfig(
        out=args.out, seed=args.seed, device=args.device, ae_minutes=args.ae_minutes, ldm_minutes=args.ldm_minutes,
        session_minutes=args.session_minutes, prior_minutes=args.prior_minutes, prior_max_steps=args.prior_max_steps, init_autoencoder=args.init_autoencoder,
        distill_minutes=args.distill_minutes, distill_rounds=args.distill_rounds,
        teacher_steps=args.teacher_steps if args.teacher_steps is not None else (0 if args.distill_from else TrainConfig.teacher_steps),
        distill_from=args.distill_from,
        ae_max_steps=args.ae_max_steps, ldm_max_steps=args.ldm_max_steps, ae_batch=args.ae_batch,
        ldm_batch=args.ldm_batch, ae_lr=args.ae_lr, ldm_lr=args.ldm_lr, ema_decay=args.ema_decay, bf16=args.bf16,
        occupancy_weight=args.occupancy_weight, occupancy_new_weight=args.occupancy_new_weight,
        occupancy_frames=args.occupancy_frames,
        mirror_aug=not args.no_mirror, val_windows=args.val_windows, val_every_s=args.val_every,
        ckpt_every_s=args.ckpt_every, progress=not args.no_progress, select_metric=args.select_metric,
        data=f"{args.data}|{args.grid}",
    )
    if args.resume_from:
        copy_train_state(Path(args.resume_from), Path(args.out))
    grid = FORECAST_GRIDS[args.grid]
    print(f"[train-ldm] loading {args.data} (train, val) on the {args.grid} grid", flush=True)
    roots = [r.strip() for r in args.data.split(",") if r.strip()]

    def windows(split: str, **kw):
        sets = [OGMWindowDataset(r, split, grid=grid, progress=cfg.progress, **kw) for r in roots]
        return sets[0] if len(sets) == 1 else ConcatWindows(sets)

    train_ds = windows("train", stride=args.window_stride)
    val_ds = windows("val")
    print(f"[train-ldm] {len(train_ds)} train windows, {len(val_ds)} val windows; out {cfg.out}", flush=True)
    command = "forte-gym train-ldm " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "forte-gym train-ldm"
    path = Trainer(cfg, model_cfg, train_ds, val_ds, command=command).run()
    if path is None:
        print(f"[train-ldm] paused (--session-minutes); run the same command again to continue {cfg.out}", flush=True)
        return 0
    print(f"[train-ldm] done: {path} (+ {path.with_suffix('.json').name})", flush=True)
    return 0


def copy_train_state(src: Path, out: Path) -> None:
    """Copy a committed training state (state.json, checkpoints, logs) into a new run folder."""
    import shutil

    if not (src / "state.json").is_file():
        raise SystemExit(f"--resume-from {src}: no state.json there (expected a train-ldm run folder)")
    if (out / "state.json").is_file():
        print(f"[train-ldm] {out} already has a training state; --resume-from {src} ignored", flush=True)
        return
    out.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.is_file():
            shutil.copy2(f, out / f.name)
    print(f"[train-ldm] training state copied from {src} into {out}", flush=True)
