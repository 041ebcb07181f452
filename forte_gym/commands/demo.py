"""``forte-gym demo``: the README's main job.

Runs the FORTE policy (by default FORTE (DWA) with the best predictor available: the shipped
``ldm-occ`` weights, else the ``ldm`` ones, else copy-last; DWA reads the LDM's samples as
hypotheses, ``policies.forte.FORTE_CHANCE_ALPHA``) on ForteCorridor-v0 for a few episodes, prints each episode's
outcome, time to goal and per-stage timings, and writes a GIF with the policy's overlays
(OGM, forecast, TSR candidates and chosen path). ``--policy`` takes any registered method
(``policies.make_policy``: ``goal-seeking``, ``height``, ``scope-rt``, ...).
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env-id", default="ForteCorridor-v0", help="registered env id")
    parser.add_argument("--policy", default="forte-dwa",
                        help="a registered method (forte-gym eval-nav --list): forte-dwa, forte-teb, dwa-plain, "
                             "goal-seeking, height, scope-rt, ...")
    parser.add_argument("--predictor", default="default",
                        help="for methods that use one: default (ldm-occ, else ldm, whichever weights ship, else copy-last) | ldm-occ | ldm | "
                             "cv-track | copy-last | oracle | ...")
    parser.add_argument("--overrides", default="{}",
                        help='JSON dict of the method\'s config overrides, as eval-nav\'s (e.g. \'{"n_samples": 4}\')')
    parser.add_argument("--compile", action="store_true",
                        help="torch.compile the LDM's networks (LDMPredictor(compile=True)): the first control "
                             "step compiles (about a minute); on the 2-core AMD EPYC steadier, not reliably faster (docs/timings.md)")
    parser.add_argument("--episodes", type=int, default=3, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (then seed+1, ...)")
    parser.add_argument("--gif", default="runs/demo/demo.gif", help="GIF of the first episode ('' to skip)")
    parser.add_argument("--fps", type=int, default=10, help="GIF frame rate (10 = real time)")
    parser.add_argument("--px-per-m", type=float, default=64.0,
                        help="GIF scale in pixels per metre (64: the corridor's frames are 1,044 px wide)")
    parser.add_argument("--torch-threads", type=int, default=2, help="torch.set_num_threads for the predictor")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import imageio.v2 as imageio
    import numpy as np

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.rollout import rollout
    from forte_gym.threads import set_torch_threads

    set_torch_threads(args.torch_threads)
    env = gym.make(args.env_id, render_mode="rgb_array" if args.gif else None)
    if args.gif:
        env.unwrapped.set_render_scale(args.px_per_m)
    from policies import get_method

    method = get_method(args.policy)
    import json

    overrides = json.loads(args.overrides)
    if not isinstance(overrides, dict):
        raise SystemExit(f"--overrides must be a JSON object, got {args.overrides!r}")
    if args.compile:
        overrides["predictor_kwargs"] = {**overrides.get("predictor_kwargs", {}), "compile": True}
    policy = method.make(**method.options(None if args.predictor == "default" else args.predictor, overrides))
    if hasattr(policy, "attach_env"):
        policy.attach_env(env)
    predictor = getattr(policy, "predictor_name", None)
    label = args.policy + (f" (predictor: {predictor})" if predictor else "")
    frames: list[np.ndarray] = []
    n_success = 0
    print(f"{args.env_id}: {label}, {args.episodes} episode(s), torch threads {args.torch_threads}")
    for ep in range(args.episodes):
        record = bool(args.gif) and ep == 0
        if record and hasattr(policy, "draw_overlay"):
            env.unwrapped.set_render_overlay(policy.draw_overlay)
        if hasattr(policy, "clear_timings"):
            policy.clear_timings()
        ro = rollout(env, policy, args.seed + ep, on_frame=(lambda e: frames.append(e.render())) if record else None)
        info = ro.info
        env.unwrapped.set_render_overlay(None)
        n_success += info["outcome"] == "success"
        ttg = f"{info['sim_time']:.1f} s" if info["outcome"] == "success" else "-"
        line = (f"  episode {ep} (seed {args.seed + ep}): outcome={str(info['outcome']):<21} "
                f"time to goal={ttg:<7} (episode time {info['sim_time']:.1f} s)")
        if hasattr(policy, "timing_summary"):
            t = policy.timing_summary()
            line += "  median ms: " + ", ".join(f"{k} {v:.1f}" for k, v in t.items())
        print(line)
    print(f"success rate: {n_success}/{args.episodes}")
    env.close()
    if args.gif and frames:
        path = Path(args.gif)
        path.parent.mkdir(parents=True, exist_ok=True)
        if hasattr(policy, "draw_overlay"):  # the overlay's colours, explained under every frame
            from policies.overlay import legend_strip

            tau = int(getattr(getattr(policy, "config", None), "tau", 10))
            legend = legend_strip(frames[0].shape[1], tau=tau, dt=float(env.unwrapped.dt))
            frames = [np.vstack([f, legend]) for f in frames]
        imageio.mimsave(path, frames[::2], duration=2.0 / args.fps, loop=0)
        print(f"wrote {path} ({len(frames[::2])} frames, episode 0)")
    return 0
