"""Training the HEIGHT-style agent with stable-baselines3 PPO or sb3-contrib RecurrentPPO
(``forte-gym train-height``).

HEIGHT's PPO (CrowdNav_HEIGHT config: 28 envs x 30-step rollouts, 5 epochs, 2 minibatches,
clip 0.2, clipped value loss, value coefficient 0.5, entropy 0.01, GAE 0.95, gamma 0.99, Adam
5e-5 linearly decayed, gradient clip 0.5, 2e8 steps, a GRU of 128) scaled to a small CPU
machine: ``n_envs`` envs x ``n_steps`` rollouts, the same epochs, minibatch count, clip, loss
coefficients, GAE, gamma and gradient clip, and a larger learning rate (``lr``, linearly
decayed to 0 over ``total_steps``) because the budget is about 1/1000 of HEIGHT's steps.

The defaults are the recurrent agent's (``arch="recurrent"``, see below): 28 -> 8 envs, all
stepped in this process (``vec_env="dummy"``, one core), 30-step rollouts (240 samples per
update instead of 840, minibatches of 120), clipped value loss 0.2, lr 5e-5 -> 3e-4, 2e8 -> a
few 1e5 steps, 32 held-out episodes (``eval_per_env`` 4).

The feed-forward agent (``arch="feedforward"``; the shipped ``height_ppo.zip``) ran 28 -> 2
envs (``SubprocVecEnv``), 30 -> 128 rollout steps (256 samples per update, minibatches of
128), lr 3e-4, no value clipping, no GRU (``network.py``): ``--arch feedforward --n-envs 2
--n-steps 128 --clip-range-vf 0 --vec-env subproc --eval-per-env 2 --total-steps 600000``.
The action space is HEIGHT's increments: in two 20k-step runs side by
side (1 env each, same seed) the held-out return of the increment agent rose from -47.0 to
-21.6 while the continuous-box agent's fell from -20.1 to -28.4 (neither succeeded yet). At 16
envs x 64 steps in 8 minibatches (a later measurement; ``docs/baselines.md``, ``docs/results/height/``) the continuous box
(``log_std_init`` -1) learned at least as fast as the increments, and neither beat the shipped
increment agent on the held-out episodes within 0.5-1.2M steps.

A run folder holds ``config.json``, SB3's ``progress.csv`` (the logger's CSV), ``eval_log.csv``
(one row per held-out evaluation, the first at step 0 = the untrained policy) and its plot
``learning_curve.png``,
``evaluations.npz`` (``EvalCallback``'s), ``best_model.zip`` (best mean held-out return) and
``checkpoints/height_ppo_<steps>_steps.zip``. ``resume=True`` continues from the newest
checkpoint with ``reset_num_timesteps=False`` (the learning-rate schedule continues too; the
previous ``progress.csv`` is kept as ``progress_until_<steps>.csv``). ``init_from`` starts a
fresh run from the policy weights of an agent zip (fine-tuning: this run's hyperparameters and a
fresh optimizer; the step count starts at 0 and the first evaluation is the loaded policy).

``arch`` (``--arch``) picks the agent: ``"recurrent"`` (the default) is
sb3-contrib's ``RecurrentPPO`` with the HEIGHT extractor followed by an LSTM of 128 (actor and
critic one each; HEIGHT has one GRU of 128: sb3-contrib has no GRU, and its shared LSTM would
take no value gradient) and HEIGHT's PPO settings scaled to one core: 30-step rollouts (HEIGHT's
BPTT length), 5 epochs, 2 minibatches, clipped value loss (``clip_range_vf`` 0.2; SB3 clips the
new value around the old one and takes that loss, HEIGHT the max of the clipped and unclipped
losses), lr linearly decayed; its ``n_envs`` envs are stepped in one process (``vec_env``
``"dummy"``) instead of 28 processes. ``"feedforward"`` is the earlier SB3 PPO agent
(``--arch feedforward --n-envs 2 --n-steps 128 --lr 3e-4 --clip-range-vf 0 --vec-env subproc``
are its shipped settings). ``init_from`` with a feed-forward zip and a recurrent run loads the
extractor's weights only (the LSTMs and heads start fresh).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import re
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
)
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from baselines.height.observation import HeightObsConfig
from baselines.height.plots import plot_learning_curve, read_rollout_log
from baselines.height.policy import (
    HeightConfig,
    height_policy_kwargs,
    load_actor_critic,
    wrap_height_env,
    write_height_config,
)
from baselines.height.scenarios import ScenarioMix, eval_episodes
from forte_gym.registration import ENV_IDS
from forte_gym.rollout import rollout

EVAL_FIELDS = ("timesteps", "success_rate", "mean_return", "std_return", "mean_length", "wall_s")


@dataclass(frozen=True)
class TrainConfig:
    """One ``train-height`` run."""

    out: str = "runs/height"
    arch: str = "recurrent"  # "recurrent" (RecurrentPPO, LSTM 128; HEIGHT's GRU) or "feedforward" (PPO)
    lstm_hidden_size: int = 128  # recurrent (HEIGHT: GRU of 128)
    action: str = "increments"  # "increments" (HEIGHT) or "continuous"
    log_std_init: float = 0.0  # continuous: initial log std of the Gaussian policy (in the [-1, 1] box)
    obstacles: str = "static"  # "static" (HEIGHT, privileged) or "raw"
    total_steps: int = 1_000_000  # env steps the learning-rate schedule spans
    minutes: float = 0.0  # wall-clock budget of this invocation (0 = until total_steps)
    n_envs: int = 8  # envs (HEIGHT: 28 processes)
    vec_env: str = "dummy"  # "dummy": all envs in this process (one core), "subproc": one process each
    n_steps: int = 30  # rollout steps per env per update (HEIGHT: 30)
    n_epochs: int = 5
    n_minibatches: int = 2
    lr: float = 3e-4  # initial Adam learning rate, linearly decayed (HEIGHT: 5e-5)
    clip_range_vf: float = 0.2  # clipped value loss (HEIGHT: clipped, 0.2); 0 = unclipped
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    seed: int = 0
    eval_every: int = 50_000  # env steps between held-out evaluations
    eval_per_env: int = 4  # held-out seeds per registered env id (4 x 8 ids = the 32 held-out episodes)
    ckpt_every: int = 50_000  # env steps between checkpoints
    env_ids: tuple[str, ...] = ENV_IDS
    torch_threads: int = 1
    progress: bool = True
    init_from: str = ""  # agent zip whose policy weights start a fresh run ("" = random init)


def _make_train_env(rank: int, cfg: TrainConfig, agent: HeightConfig, seed_offset: int = 0):
    env = wrap_height_env(ScenarioMix(cfg.env_ids), agent)
    env.reset(seed=cfg.seed * 1000 + rank + seed_offset)
    return env


def _make_eval_env(cfg: TrainConfig, agent: HeightConfig):
    return wrap_height_env(ScenarioMix(cfg.env_ids, episodes=eval_episodes(cfg.eval_per_env, cfg.env_ids)), agent)


def make_train_vec_env(cfg: TrainConfig, agent: HeightConfig, seed_offset: int = 0) -> VecEnv:
    """``n_envs`` randomized scenario mixes, each seeded from ``cfg.seed``, its rank and
    ``seed_offset`` (the resumed step count, so a resumed run draws new episodes;
    ``SubprocVecEnv`` when n_envs > 1 and ``vec_env == "subproc"``)."""
    fns = [partial(_make_train_env, i, cfg, agent, seed_offset) for i in range(cfg.n_envs)]
    if cfg.n_envs == 1 or cfg.vec_env == "dummy":
        return DummyVecEnv(fns)
    return SubprocVecEnv(fns)


def linear_schedule(lr: float):
    """SB3 schedule: ``lr * progress_remaining`` (1 -> 0 over the run)."""
    return lambda progress_remaining: lr * progress_remaining


def algorithm(cfg_or_agent: TrainConfig | HeightConfig) -> type[BaseAlgorithm]:
    """``RecurrentPPO`` (sb3-contrib) for a recurrent agent, else SB3's ``PPO``."""
    if cfg_or_agent.arch == "recurrent":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    return PPO


def new_model(cfg: TrainConfig, agent: HeightConfig, env: VecEnv, logger_dir: str | None = None) -> BaseAlgorithm:
    """A fresh PPO (or RecurrentPPO) with HEIGHT's hyperparameters scaled to ``cfg``."""
    rollout = cfg.n_envs * cfg.n_steps
    policy = "MultiInputLstmPolicy" if agent.recurrent else "MultiInputPolicy"
    return algorithm(agent)(policy, env, learning_rate=linear_schedule(cfg.lr), n_steps=cfg.n_steps,
                            batch_size=rollout // cfg.n_minibatches, n_epochs=cfg.n_epochs, gamma=cfg.gamma,
                            gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range,
                            clip_range_vf=cfg.clip_range_vf if cfg.clip_range_vf > 0 else None,
                            ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef, max_grad_norm=cfg.max_grad_norm,
                            policy_kwargs=height_policy_kwargs(agent), seed=cfg.seed, device="cpu", verbose=0)


EXTRACTOR_PREFIXES = ("features_extractor.", "pi_features_extractor.", "vf_features_extractor.")


def init_weights(model: BaseAlgorithm, zip_path: str | Path, agent: HeightConfig) -> list[str]:
    """Load the policy weights of the agent zip ``zip_path`` into ``model`` (fine-tuning); returns
    the keys loaded. Its :class:`HeightConfig` must be this run's, so the networks and spaces
    match, except that a feed-forward zip may start a recurrent run of the same interface: then
    only the HEIGHT extractor's weights are loaded (the LSTMs and heads stay fresh)."""
    net, saved = load_actor_critic(zip_path)
    if saved == agent:
        model.policy.load_state_dict(net.state_dict())
        return list(net.state_dict())
    if agent.recurrent and not saved.recurrent and dataclasses.replace(saved, arch=agent.arch,
                                                                       lstm_hidden_size=agent.lstm_hidden_size) == agent:
        state = {k: v for k, v in net.state_dict().items() if k.startswith(EXTRACTOR_PREFIXES)}
        missing, unexpected = model.policy.load_state_dict(state, strict=False)
        assert not unexpected, unexpected
        return list(state)
    raise ValueError(f"--init-from {zip_path}: its agent config {saved.to_dict()} is not this run's "
                     f"{agent.to_dict()} (pass the same --action / --obstacles)")


class StatefulPredictor:
    """``predict(obs, episode_start=...)`` of a recurrent SB3 model that keeps its LSTM state
    between calls (``rollout`` passes none back); zeroed at episode starts by the model."""

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model, self.state = model, None

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        action, self.state = self.model.predict(observation, state=self.state if state is None else state,
                                                episode_start=episode_start, deterministic=deterministic)
        return action, self.state


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the most steps in ``out/checkpoints`` (None if there is none)."""
    found = [(checkpoint_steps(p), p) for p in (out / "checkpoints").glob("height_ppo_*_steps.zip")]
    return max(found)[1] if found else None


def checkpoint_steps(path: Path) -> int:
    """The step count in a ``height_ppo_<steps>_steps.zip`` name."""
    m = re.search(r"_(\d+)_steps\.zip$", Path(path).name)
    if m is None:
        raise ValueError(f"not a checkpoint name: {path}")
    return int(m.group(1))


class HeldOutEval(EvalCallback):
    """SB3's ``EvalCallback`` on the fixed held-out episode list (rewound before every
    evaluation, so each one plays the same episodes), plus one ``eval_log.csv`` row per
    evaluation, an evaluation at the start of a fresh run (the untrained policy), and the
    best return restored from the log on resume."""

    def __init__(self, eval_env: VecEnv, out: Path, agent: HeightConfig, **kw: Any) -> None:
        super().__init__(eval_env, best_model_save_path=str(out), log_path=str(out), deterministic=True,
                         verbose=0, **kw)
        self.agent = agent
        self.best_path = out / "best_model.zip"
        self.csv_path = out / "eval_log.csv"
        self.t0 = time.time()
        if self.csv_path.is_file():
            rows = list(csv.DictReader(self.csv_path.open()))
            if rows:
                self.best_mean_reward = max(float(r["mean_return"]) for r in rows)

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if self.num_timesteps == 0:
            self._evaluate()

    def _evaluate(self) -> None:
        saved = self.n_calls
        self.n_calls = self.eval_freq  # make EvalCallback evaluate now
        self._on_step()
        self.n_calls = saved

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        self.eval_env.env_method("rewind")
        n_before, best_before = len(self.evaluations_timesteps), self.best_mean_reward
        keep_going = super()._on_step()
        if len(self.evaluations_timesteps) > n_before:
            self._log_row()
        if self.best_mean_reward > best_before and self.best_path.is_file():
            write_height_config(self.best_path, self.agent)  # so the best model loads as a HeightPolicy
        return keep_going

    def _log_row(self) -> None:
        res, lengths = np.asarray(self.evaluations_results[-1]), np.asarray(self.evaluations_length[-1])
        row = {"timesteps": self.num_timesteps, "success_rate": float(np.mean(self._is_success_buffer)) if
               self._is_success_buffer else float("nan"), "mean_return": float(res.mean()),
               "std_return": float(res.std()), "mean_length": float(lengths.mean()),
               "wall_s": round(time.time() - self.t0, 1)}
        new = not self.csv_path.is_file()
        with self.csv_path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
            if new:
                w.writeheader()
            w.writerow(row)
        print(f"[train-height] eval at {row['timesteps']} steps: success {row['success_rate']:.2f}, "
              f"return {row['mean_return']:.2f}, length {row['mean_length']:.0f}", flush=True)


class WallClockBudget(BaseCallback):
    """Stop learning after ``minutes`` of wall clock (0 = never)."""

    def __init__(self, minutes: float) -> None:
        super().__init__()
        self.limit_s, self.t0 = 60.0 * minutes, time.time()

    def _on_step(self) -> bool:
        return not (self.limit_s > 0 and time.time() - self.t0 > self.limit_s)


class TqdmProgress(BaseCallback):
    """A tqdm bar over env steps (SB3's own bar needs ``rich``)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.bar.n)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def agent_config(cfg: TrainConfig) -> HeightConfig:
    return HeightConfig(obs=HeightObsConfig(obstacles=cfg.obstacles), action=cfg.action,
                        log_std_init=cfg.log_std_init if cfg.action == "continuous" else 0.0, arch=cfg.arch,
                        lstm_hidden_size=cfg.lstm_hidden_size if cfg.arch == "recurrent" else 128)


def train(cfg: TrainConfig, resume: bool = False) -> Path:
    """Run (or continue) training; returns the path of the final checkpoint."""
    import torch

    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    agent = agent_config(cfg)
    ckpt = latest_checkpoint(out) if resume else None
    env = make_train_vec_env(cfg, agent, checkpoint_steps(ckpt) if ckpt else 0)
    eval_env = DummyVecEnv([partial(_make_eval_env, cfg, agent)])
    if ckpt is not None:
        model = algorithm(agent).load(ckpt, env=env, device="cpu")
        print(f"[train-height] resuming from {ckpt} at {model.num_timesteps} steps", flush=True)
    else:
        if resume:
            print(f"[train-height] --resume: no checkpoint in {out / 'checkpoints'}; starting fresh", flush=True)
        model = new_model(cfg, agent, env)
        if cfg.init_from:
            keys = init_weights(model, cfg.init_from, agent)
            print(f"[train-height] fresh run from {len(keys)} weight tensors of {cfg.init_from}", flush=True)
        for f in ("eval_log.csv", "progress.csv"):
            (out / f).unlink(missing_ok=True)
    if ckpt is not None and (out / "progress.csv").is_file():  # SB3's CSV logger truncates its file
        (out / "progress.csv").rename(out / f"progress_until_{model.num_timesteps}.csv")
    (out / "config.json").write_text(json.dumps({"train": dataclasses.asdict(cfg), "agent": agent.to_dict()}, indent=2))
    model.set_logger(configure(str(out), ["csv"] + (["stdout"] if not cfg.progress else [])))
    remaining = max(0, cfg.total_steps - model.num_timesteps)
    per_call = max(1, cfg.eval_every // cfg.n_envs)
    callbacks = [HeldOutEval(eval_env, out, agent, n_eval_episodes=len(eval_episodes(cfg.eval_per_env, cfg.env_ids)),
                             eval_freq=per_call),
                 CheckpointCallback(max(1, cfg.ckpt_every // cfg.n_envs), str(out / "checkpoints"), "height_ppo"),
                 WallClockBudget(cfg.minutes)]
    if cfg.progress:
        callbacks.append(TqdmProgress(cfg.total_steps))
    t0, s0 = time.time(), model.num_timesteps
    model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=ckpt is None,
                log_interval=1)
    rate = (model.num_timesteps - s0) / max(1e-9, time.time() - t0)
    final = out / "checkpoints" / f"height_ppo_{model.num_timesteps}_steps.zip"
    model.save(final)
    for p in (final, out / "best_model.zip"):
        if p.is_file():
            write_height_config(p, agent)
    if (out / "eval_log.csv").is_file():
        plot_learning_curve(out / "eval_log.csv", out / "learning_curve.png", rollouts=read_rollout_log(out))
    print(f"[train-height] {model.num_timesteps} steps ({rate:.0f} steps/s this session); final {final}", flush=True)
    env.close()
    eval_env.close()
    return final


def evaluate_agent(model: BaseAlgorithm, cfg: TrainConfig,
                   episodes: list[tuple[str, dict[str, Any], int]]) -> dict[str, Any]:
    """Play ``episodes`` deterministically with ``model`` on HEIGHT-wrapped envs: success rate,
    mean return and the outcome of each episode (a recurrent model keeps its LSTM state within
    an episode and starts each from zeros)."""
    agent = agent_config(cfg)
    if agent.recurrent:
        model = StatefulPredictor(model)
    env = wrap_height_env(ScenarioMix(cfg.env_ids, episodes=episodes), agent, monitor=False)
    outcomes, returns = [], []
    for _ in episodes:  # the mix plays its fixed episodes in order (reset without a seed)
        ro = rollout(env, model, record=False)
        outcomes.append(ro.info.get("outcome"))
        returns.append(ro.total_reward)
    env.close()
    return {"success_rate": float(np.mean([o == "success" for o in outcomes])), "mean_return": float(np.mean(returns)),
            "outcomes": outcomes}
