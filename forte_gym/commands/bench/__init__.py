"""``forte-gym bench TARGET``: the speed and memory benchmarks, one target each.

* ``env`` (:mod:`.env`): env steps per second for every registered id;
* ``mapping`` (:mod:`.mapping`): OGM construction, alignment, static map, grid transform, loader;
* ``planning`` (:mod:`.planning`): per-cycle time of TSR, DWA, TEB-like, MPPI and the lattice;
* ``ldm`` (:mod:`.ldm`): the LDM forecast's latency in several thread layouts;
* ``step`` (:mod:`.step`): the FORTE control step per stage, median and p95;
* ``soak`` (:mod:`.soak`): many episodes in one process, resident memory per block (not in CI).

Each prints the machine it ran on beside its numbers. ``forte-gym bench TARGET --help`` lists
a target's options.
"""
from __future__ import annotations

import argparse
import importlib

# target -> (module, one-line help)
TARGETS: dict[str, tuple[str, str]] = {
    "env": ("forte_gym.commands.bench.env", "env steps per second for every registered id"),
    "mapping": ("forte_gym.commands.bench.mapping",
                "speed of OGM construction, alignment, static map, grid transform, loader"),
    "planning": ("forte_gym.commands.bench.planning", "per-cycle time of TSR, DWA, TEB-like, MPPI and the lattice"),
    "ldm": ("forte_gym.commands.bench.ldm",
            "LDM forecast latency in several thread layouts, side by side, on inputs from a drive"),
    "step": ("forte_gym.commands.bench.step", "the FORTE control step per stage: median and p95 ms"),
    "soak": ("forte_gym.commands.bench.soak", "many episodes in one process, resident memory per block (not in CI)"),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="target", required=True, metavar="TARGET")
    for name, (module, help_text) in TARGETS.items():
        importlib.import_module(module).add_arguments(sub.add_parser(name, help=help_text, description=help_text))


def run(args: argparse.Namespace) -> int:
    return int(importlib.import_module(TARGETS[args.target][0]).run(args) or 0)
