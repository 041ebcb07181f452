"""``forte-gym train-height``: train the HEIGHT-style DRL baseline (stable-baselines3 PPO) on a
randomized mix of the registered scenarios, evaluating on held-out seeds.

The run folder (``--out``) gets ``config.json``, ``progress.csv`` (SB3's logger), ``eval_log.csv``
(held-out success rate and return per evaluation; the first row is the untrained policy),
``best_model.zip`` and ``checkpoints/``. ``--resume`` continues from the newest checkpoint
(``reset_num_timesteps=False``). Copy ``best_model.zip`` to
``baselines/height/assets/height_ppo.zip`` to make it the shipped ``height`` method.

Example (the shipped model)::

    forte-gym train-height --out runs/height --total-steps 600000 --minutes 35
    forte-gym train-height --out runs/height --total-steps 600000 --minutes 35 --resume
    forte-gym train-height --out runs/height_ft --init-from baselines/height/assets/height_ppo.zip ...
"""
from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from baselines.height.train import TrainConfig

    d = TrainConfig()
    p.add_argument("--out", default=d.out, help="run folder (logs, checkpoints, best model)")
    p.add_argument("--init-from", default=d.init_from,
                   help="agent zip whose policy weights start this (fresh) run: fine-tuning with these settings")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--action", choices=("increments", "continuous"), default=d.action,
                   help="HEIGHT's 9 velocity increments or the continuous (v, omega) box")
    p.add_argument("--log-std-init", type=float, default=d.log_std_init,
                   help="continuous actions: initial log std of the Gaussian policy in the [-1, 1] box")
    p.add_argument("--obstacles", choices=("static", "raw"), default=d.obstacles,
                   help="obstacle scan: static geometry only (HEIGHT, privileged) or the raw scan")
    p.add_argument("--total-steps", type=int, default=d.total_steps, help="env steps the lr schedule spans")
    p.add_argument("--minutes", type=float, default=d.minutes, help="wall-clock budget of this invocation (0 = none)")
    p.add_argument("--n-envs", type=int, default=d.n_envs, help="env processes (SubprocVecEnv when > 1)")
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="rollout steps per env per update")
    p.add_argument("--n-epochs", type=int, default=d.n_epochs, help="PPO epochs per update")
    p.add_argument("--n-minibatches", type=int, default=d.n_minibatches,
                   help="minibatches per epoch (batch = n_envs x n_steps / n_minibatches)")
    p.add_argument("--lr", type=float, default=d.lr, help="initial learning rate (linear decay to 0)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--eval-every", type=int, default=d.eval_every, help="env steps between held-out evaluations")
    p.add_argument("--eval-per-env", type=int, default=d.eval_per_env, help="held-out seeds per env id")
    p.add_argument("--ckpt-every", type=int, default=d.ckpt_every, help="env steps between checkpoints")
    p.add_argument("--envs", default=",".join(d.env_ids), help="comma-separated env ids of the mix")
    p.add_argument("--torch-threads", type=int, default=d.torch_threads)
    p.add_argument("--no-progress", action="store_true", help="no tqdm bar (SB3 prints its table instead)")


def run(args: argparse.Namespace) -> int:
    from baselines.height.train import TrainConfig, train

    cfg = TrainConfig(
        out=args.out, action=args.action, log_std_init=args.log_std_init, obstacles=args.obstacles,
        total_steps=args.total_steps, minutes=args.minutes, n_envs=args.n_envs, n_steps=args.n_steps,
        n_epochs=args.n_epochs, n_minibatches=args.n_minibatches, lr=args.lr, seed=args.seed,
        eval_every=args.eval_every, eval_per_env=args.eval_per_env, ckpt_every=args.ckpt_every,
        env_ids=tuple(e for e in args.envs.split(",") if e), torch_threads=args.torch_threads,
        progress=not args.no_progress, init_from=args.init_from,
    )
    train(cfg, resume=args.resume)
    return 0
