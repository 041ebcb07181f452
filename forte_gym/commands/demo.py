"""``forte-gym demo``: the built-in goal-seeking controller on ForteCorridor-v0, with a GIF."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env-id", default="ForteCorridor-v0", help="registered env id")
    parser.add_argument("--episodes", type=int, default=3, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (then seed+1, ...)")
    parser.add_argument("--gif", default="runs/demo/demo.gif", help="GIF of the first episode ('' to skip)")
    parser.add_argument("--fps", type=int, default=10, help="GIF frame rate (10 = real time)")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import imageio.v2 as imageio
    import numpy as np

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.sim.controllers import GoalSeekingController

    env = gym.make(args.env_id, render_mode="rgb_array" if args.gif else None)
    policy = GoalSeekingController()
    frames: list[np.ndarray] = []
    n_success = 0
    print(f"{args.env_id}: GoalSeekingController, {args.episodes} episode(s)")
    for ep in range(args.episodes):
        obs, info = env.reset(seed=args.seed + ep)
        done = False
        record = bool(args.gif) and ep == 0
        while not done:
            if record:
                frames.append(env.render())
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        if record:
            frames.append(env.render())
        n_success += info["outcome"] == "success"
        ttg = f"{info['sim_time']:.1f} s" if info["outcome"] == "success" else "-"
        print(f"  episode {ep} (seed {args.seed + ep}): outcome={info['outcome']:<21} time to goal={ttg}"
              f"  (episode time {info['sim_time']:.1f} s)")
    print(f"success rate: {n_success}/{args.episodes}")
    env.close()
    if args.gif:
        path = Path(args.gif)
        path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(path, frames[::2], duration=2.0 / args.fps, loop=0)
        print(f"wrote {path} ({len(frames[::2])} frames, episode 0)")
    return 0
