"""``forte-gym render-scenarios``: a picture of every scenario (docs/scenarios/<id>.png).

Each picture shows the scene shortly after the start: walls and pillars, the robot start
(yellow) and goal (red cross), the pedestrians with their headings (blue) and their routes
(light blue polylines, arrow at the end).
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="docs/scenarios", help="output folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time", type=float, default=3.0, help="seconds of simulation before the snapshot")
    parser.add_argument("--ids", nargs="*", default=None)


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import imageio.v2 as imageio
    import numpy as np

    import forte_gym  # noqa: F401
    from forte_gym.registration import ENV_IDS

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for env_id in args.ids or ENV_IDS:
        env = gym.make(env_id, render_mode="rgb_array")
        env.reset(seed=args.seed)
        for _ in range(int(round(args.time / env.unwrapped.dt))):
            env.step(np.zeros(2, np.float32))  # the robot waits at its start
        frame = env.unwrapped.render_frame(show_routes=True)
        path = out / f"{env_id}.png"
        imageio.imwrite(path, frame)
        print(f"wrote {path} {frame.shape[1]}x{frame.shape[0]}")
        env.close()
    return 0
