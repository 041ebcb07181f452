"""``forte-gym collect``: collect an OGM dataset in the OGM-Turtlebot2 layout."""
from __future__ import annotations

import argparse
import time

# forte_gym.sim.crowd's CROWD_MODELS and ROBOT_INTERACTIONS (spelt out: the CLI stays light)
CROWD_MODELS = ("social_force", "pedsim")
ROBOT_INTERACTIONS = ("invisible", "visible", "partial")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="dataset root to create")
    p.add_argument("--small", action="store_true", help="a few thousand frames (3000/600/900) instead of ~67k/11k/17k")
    p.add_argument("--seed", type=int, default=0, help="base seed (splits use disjoint seed ranges)")
    p.add_argument("--envs", default="", help="comma-separated env ids (default: every registered id)")
    p.add_argument("--frames", default="", help="override frames per split, e.g. 67000,11000,17000")
    p.add_argument("--workers", type=int, default=1, help="rollout processes (results are identical for any count)")
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (for logs and CI)")
    p.add_argument("--crowd-model", choices=CROWD_MODELS, default="social_force",
                   help="crowd model of every episode (recorded in meta.json; see docs/crowd.md)")
    p.add_argument("--robot-interaction", choices=ROBOT_INTERACTIONS, default="invisible",
                   help="whether pedestrians react to the robot (recorded in meta.json; the shipped LDM "
                        "was trained on invisible social_force data)")


def run(args: argparse.Namespace) -> int:
    from forte_gym.data.collect import CollectConfig, collect

    cfg = CollectConfig.small(args.seed) if args.small else CollectConfig(seed=args.seed)
    kw = {}
    if args.crowd_model != "social_force" or args.robot_interaction != "invisible":
        kw.update(crowd_model=args.crowd_model, robot_interaction=args.robot_interaction)
    if args.envs:
        kw["env_ids"] = tuple(e.strip() for e in args.envs.split(",") if e.strip())
    if args.frames:
        n = [int(x) for x in args.frames.split(",")]
        if len(n) != 3:
            raise SystemExit("--frames needs three numbers: train,val,test")
        kw["frames"] = dict(zip(("train", "val", "test"), n))
    if kw:
        import dataclasses

        cfg = dataclasses.replace(cfg, **kw)
    t0 = time.perf_counter()
    counts = collect(args.out, cfg, workers=args.workers, overwrite=args.overwrite, progress=not args.no_progress)
    print(f"wrote {args.out}: " + ", ".join(f"{k} {v} frames" for k, v in counts.items())
          + f" in {time.perf_counter() - t0:.1f} s")
    return 0
