"""``forte-gym train-height``: train the HEIGHT-style DRL baseline (stable-baselines3 PPO) on a
randomized mix of the registered scenarios, evaluating on held-out seeds (``baselines.height.train``,
reached through the command hooks of :mod:`forte_gym.commands.hooks`).

The run folder (``--out``) gets ``config.json``, ``progress.csv`` (SB3's logger), ``eval_log.csv``
(held-out success rate and return per evaluation; the first row is the untrained policy),
``best_model.zip`` and ``checkpoints/``. ``--resume`` continues from the newest checkpoint
(``reset_num_timesteps=False``). Copy ``best_model.zip`` to
``baselines/height/assets/height_ppo.zip`` to make it the shipped ``height`` method.

``--arch recurrent`` (the default) trains sb3-contrib's RecurrentPPO (the HEIGHT extractor, then
an LSTM of 128, HEIGHT's GRU) with HEIGHT's PPO settings scaled to one core (``--n-envs`` envs
in this process, 30-step rollouts, 5 epochs, 2 minibatches, clipped value loss);
``--arch feedforward`` the earlier SB3 PPO agent. Examples (docs/baselines.md has the runs)::

    forte-gym train-height --out runs/height_rec --init-from baselines/height/assets/height_ppo.zip \
        --total-steps 400000 --minutes 60 --torch-threads 1
    forte-gym train-height --out runs/height_rec --total-steps 400000 --minutes 30 --resume
    # the earlier feed-forward agent (its shipped settings)
    forte-gym train-height --arch feedforward --n-envs 2 --n-steps 128 --lr 3e-4 --clip-range-vf 0 \
        --vec-env subproc --out runs/height --total-steps 600000 --minutes 35
"""
from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forte_gym.commands.hooks import hook

    d = hook("height.train_config")()
    p.add_argument("--out", default=d.out, help="run folder (logs, checkpoints, best model)")
    p.add_argument("--init-from", default=d.init_from,
                   help="agent zip whose policy weights start this (fresh) run: fine-tuning with these settings")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--arch", choices=("recurrent", "feedforward"), default=d.arch,
                   help="recurrent: RecurrentPPO with an LSTM after the HEIGHT extractor (HEIGHT's GRU); "
                        "feedforward: SB3 PPO (the earlier agent)")
    p.add_argument("--lstm-hidden", type=int, default=d.lstm_hidden_size, help="recurrent: LSTM size")
    p.add_argument("--action", choices=("increments", "continuous"), default=d.action,
                   help="HEIGHT's 9 velocity increments or the continuous (v, omega) box")
    p.add_argument("--log-std-init", type=float, default=d.log_std_init,
                   help="continuous actions: initial log std of the Gaussian policy in the [-1, 1] box")
    p.add_argument("--obstacles", choices=("static", "raw"), default=d.obstacles,
                   help="obstacle scan: static geometry only (HEIGHT, privileged) or the raw scan")
    p.add_argument("--total-steps", type=int, default=d.total_steps, help="env steps the lr schedule spans")
    p.add_argument("--minutes", type=float, default=d.minutes, help="wall-clock budget of this invocation (0 = none)")
    p.add_argument("--n-envs", type=int, default=d.n_envs, help="envs stepped together (HEIGHT: 28)")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=d.vec_env,
                   help="dummy: all envs in this process (one core); subproc: a process per env")
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="rollout steps per env per update")
    p.add_argument("--n-epochs", type=int, default=d.n_epochs, help="PPO epochs per update")
    p.add_argument("--n-minibatches", type=int, default=d.n_minibatches,
                   help="minibatches per epoch (batch = n_envs x n_steps / n_minibatches)")
    p.add_argument("--lr", type=float, default=d.lr,
                   help="initial learning rate, linear decay to 0 (HEIGHT: 5e-5 over 2e8 steps; default larger for "
                        "runs of 1e5-1e6 steps)")
    p.add_argument("--clip-range-vf", type=float, default=d.clip_range_vf,
                   help="clipped value loss range (HEIGHT: 0.2); 0 = unclipped")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--eval-every", type=int, default=d.eval_every, help="env steps between held-out evaluations")
    p.add_argument("--eval-per-env", type=int, default=d.eval_per_env, help="held-out seeds per env id")
    p.add_argument("--ckpt-every", type=int, default=d.ckpt_every, help="env steps between checkpoints")
    p.add_argument("--envs", default=",".join(d.env_ids), help="comma-separated env ids of the mix")
    p.add_argument("--torch-threads", type=int, default=d.torch_threads)
    p.add_argument("--no-progress", action="store_true", help="no tqdm bar (SB3 prints its table instead)")


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.hooks import hook

    cfg = hook("height.train_config")(
        out=args.out, arch=args.arch, lstm_hidden_size=args.lstm_hidden, vec_env=args.vec_env,
        clip_range_vf=args.clip_range_vf, action=args.action, log_std_init=args.log_std_init, obstacles=args.obstacles,
        total_steps=args.total_steps, minutes=args.minutes, n_envs=args.n_envs, n_steps=args.n_steps,
        n_epochs=args.n_epochs, n_minibatches=args.n_minibatches, lr=args.lr, seed=args.seed,
        eval_every=args.eval_every, eval_per_env=args.eval_per_env, ckpt_every=args.ckpt_every,
        env_ids=tuple(e for e in args.envs.split(",") if e), torch_threads=args.torch_threads,
        progress=not args.no_progress, init_from=args.init_from,
    )
    hook("height.train")(cfg, resume=args.resume)
    return 0
