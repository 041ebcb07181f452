"""The one command-line entry point: ``forte-gym <subcommand>``.

Each subcommand lives in ``forte_gym/commands/<name>.py`` and defines
``add_arguments(parser)`` and ``run(args) -> int``; they are imported lazily so that
``forte-gym --help`` is fast.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# torch's OpenMP threads spin-wait for a long time by default; on a 2-core machine shared with
# any other busy process that turns a 45 ms LDM forecast into seconds. A shorter spin keeps the
# quiet-machine latency (measured 43.5 vs 42.7 ms median, N_s = 8, 2 threads) and bounds the
# contended case (two such processes: about 0.27 s instead of > 2 s); OMP_WAIT_POLICY=PASSIVE
# would cost 72 ms when quiet. Set before torch is imported; a user's value wins.
os.environ.setdefault("GOMP_SPINCOUNT", "20000")

# subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("forte_gym.commands.demo", "the main job: run a policy on ForteCorridor-v0, print outcomes, write a GIF"),
    "render-scenarios": ("forte_gym.commands.render_scenarios", "render a picture of every scenario"),
    "collect": ("forte_gym.commands.collect", "collect an OGM dataset in the OGM-Turtlebot2 layout"),
    "train-ldm": ("forte_gym.commands.train_ldm", "train the LDM predictor (autoencoder, then denoiser)"),
    "train-scope": ("forte_gym.commands.train_scope",
                    "train a SCOPE-family predictor (scope, scope++ or so-scope, distilled from a SCOPE teacher)"),
    "import-scope": ("forte_gym.commands.import_scope",
                     "convert a TempleRAIL reference checkpoint (.pth) of scope, scope++ or so-scope to our weights"),
    "train-height": ("forte_gym.commands.train_height",
                     "train the HEIGHT-style DRL baseline (SB3 PPO) on a randomized scenario mix"),
    "predict-bench": ("forte_gym.commands.predict_bench",
                      "prediction benchmark: on a dataset (--data: IoU/SSIM/NMI per step, latency) or along simulated "
                      "drives (--closed-loop: against the oracle), with the same motion metrics"),
    "eval-nav": ("forte_gym.commands.eval_nav", "navigation benchmark: success rate and time to goal per scenario"),
    "nav-report": ("forte_gym.commands.nav_report",
                   "report of eval-nav run folders: one table of (folder, method) rows, --compare (paired sign "
                   "tests), --update FILE.md (its generated tables)"),
    "trace-failures": ("forte_gym.commands.trace_failures",
                       "rerun FORTE episodes and name each failure: missed walker, late forecast, phantom block"),
    "bench": ("forte_gym.commands.bench",
              "speed and memory benchmarks: bench env | mapping | planning | ldm | step | soak"),
}

# names of earlier subcommands -> what does their job now (not subcommands: main() answers them)
RENAMED: dict[str, str] = {
    "nav-table": "forte-gym nav-report --row LABEL=FOLDER:METHOD ...",
    "nav-compare": "forte-gym nav-report --compare --row LABEL=SOURCE ...",
    "forecast-closed-loop": "forte-gym predict-bench --closed-loop",
    "bench-env": "forte-gym bench env",
    "bench-mapping": "forte-gym bench mapping",
    "bench-planning": "forte-gym bench planning",
    "bench-ldm": "forte-gym bench ldm",
    "bench-step": "forte-gym bench step",
    "soak": "forte-gym bench soak",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="forte-gym", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    argv = sys.argv[1:] if argv is None else argv
    chosen = next((a for a in argv if not a.startswith("-")), None)
    if chosen in RENAMED:
        parser.error(f"{chosen} is now `{RENAMED[chosen]}`")
    modules = {}
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            try:
                modules[name] = importlib.import_module(module)
            except ModuleNotFoundError as exc:
                parser.error(f"subcommand {name!r} is not available yet ({exc})")
            modules[name].add_arguments(p)
    args = parser.parse_args(argv)
    return int(modules[args.command].run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
