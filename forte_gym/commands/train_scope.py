"""``forte-gym train-scope``: train a SCOPE-family OGM predictor (SCOPE, SCOPE++ or SO-SCOPE,
``baselines/scope``) on a dataset in the OGM-Turtlebot2 layout.

One step is learned (the next OGM from the 10 past scans aligned to F^_{t+1}); the run lasts
``--minutes`` of wall clock on the project's budgeted loop, logs ``<out>/<method>_log.csv`` and
``<out>/val_log.csv`` (one-step val BCE; IoU at k = 1 and 10 of the re-aligned rollout beside
copy-last), checkpoints its full state as safetensors + JSON every ``--ckpt-every`` s, and
resumes when started again with the same ``--out``. SO-SCOPE is distilled from a frozen SCOPE
teacher (``--teacher``). The result is ``<out>/{scope,scope_plus_plus,so_scope}.safetensors`` + ``.json``.

The training itself is the baselines' (``baselines.scope.train``, reached through the command
hooks of :mod:`forte_gym.commands.hooks`). The optimisation follows ``--recipe``
(``baselines.scope.train.SCOPE_RECIPES``): "reference",
the default, is the published one (Adam, weight decay 1e-3, lr 1e-4 held, batch 128, 50 epochs,
float32, no EMA); "project" is the one the project used before (lr 1e-3, warm-up + cosine,
batch 64, EMA 0.995, bf16). ``--lr``, ``--batch``, ``--epochs`` and ``--bf16/--no-bf16`` override
the recipe's value. On a CPU the ``--minutes`` budget ends a run long before 50 epochs.

Example::

    forte-gym train-scope --method scope --data data/ogm --out runs/scope --minutes 25
    forte-gym train-scope --method so-scope --teacher runs/scope/scope.safetensors --data data/ogm --out runs/so-scope --minutes 10
    forte-gym train-scope --method scope++ --data data/ogm --out runs/scope++ --minutes 20 --recipe project
"""
from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forte_gym.commands.hooks import hook

    d = hook("scope.train_config")()
    p.add_argument("--method", choices=hook("scope.methods"), required=True)
    p.add_argument("--data", required=True, help="dataset root (OGM-Turtlebot2 layout)")
    p.add_argument("--out", default=d.out, help="run folder; resumes if it holds a training state")
    p.add_argument("--teacher", default="", help="SO-SCOPE: the SCOPE teacher's .safetensors")
    p.add_argument("--init", default="", help="start from these weights of the same method (fine-tune), "
                   "e.g. baselines/assets/scope.safetensors")
    p.add_argument("--recipe", choices=sorted(hook("scope.recipes")), default=d.recipe,
                   help="optimisation recipe: 'reference' (published: Adam wd 1e-3, lr 1e-4 held, batch 128, "
                   "50 epochs, float32, no EMA) or 'project' (lr 1e-3 warm-up + cosine, batch 64, EMA, bf16)")
    p.add_argument("--minutes", type=float, default=d.minutes, help="wall-clock budget")
    p.add_argument("--max-steps", type=int, default=0, help="step cap (0 = the budget and --epochs only)")
    p.add_argument("--epochs", type=int, default=None, help="passes over the training windows (default: the recipe's)")
    p.add_argument("--session-minutes", type=float, default=0.0, help="pause this invocation after so many minutes")
    p.add_argument("--batch", type=int, default=None, help="windows per step (default: the recipe's; published 128)")
    p.add_argument("--lr", type=float, default=None, help="learning rate (default: the recipe's)")
    p.add_argument("--bf16", action=argparse.BooleanOptionalAction, default=None,
                   help="bfloat16 autocast (default: the recipe's; --no-bf16 for float32)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument("--window-stride", type=int, default=2, help="stride between training window starts")
    p.add_argument("--val-windows", type=int, default=d.val_windows)
    p.add_argument("--val-every", type=float, default=d.val_every_s, help="seconds between validations")
    p.add_argument("--ckpt-every", type=float, default=d.ckpt_every_s, help="seconds between checkpoints")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.hooks import hook
    from forte_gym.data.dataset import OGMWindowDataset
    from forte_gym.threads import set_torch_threads, warn_if_bf16_emulated

    set_torch_threads(args.threads)
    train_scope = hook("scope.train")
    cfg = hook("scope.train_config").from_recipe(
        args.recipe, method=args.method, out=args.out, seed=args.seed, minutes=args.minutes, max_steps=args.max_steps,
        epochs=args.epochs, batch=args.batch, lr=args.lr, bf16=args.bf16, teacher=args.teacher, init=args.init,
        val_windows=args.val_windows, val_every_s=args.val_every, ckpt_every_s=args.ckpt_every,
        session_minutes=args.session_minutes, progress=not args.no_progress,
    )
    if cfg.bf16:
        warn_if_bf16_emulated("train-scope (pass --no-bf16 for float32)")
    print(f"[train-scope] loading {args.data} (train, val)", flush=True)
    train_ds = OGMWindowDataset(args.data, "train", stride=args.window_stride, progress=cfg.progress)
    val_ds = OGMWindowDataset(args.data, "val", progress=cfg.progress)
    val_roll = OGMWindowDataset(args.data, "val", mode="scope", progress=cfg.progress)
    print(f"[train-scope] {args.method}: {len(train_ds)} train windows, {len(val_ds)} val windows; out {cfg.out}", flush=True)
    command = "forte-gym train-scope " + " ".join(sys.argv[2:])
    path = train_scope(cfg, train_ds, val_ds, val_roll, sensor=train_ds.sensor, command=command)
    if path is None:
        print(f"[train-scope] paused (--session-minutes); run the same command again to continue {cfg.out}", flush=True)
        return 0
    print(f"[train-scope] done: {path} (+ {path.with_suffix('.json').name})", flush=True)
    return 0
