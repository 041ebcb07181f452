"""``forte-gym import-scope``: convert a TempleRAIL reference checkpoint (``.pth``) of SCOPE,
SCOPE++ or SO-SCOPE into our weights format (``baselines/scope/reference.py``, reached through
the command hooks of :mod:`forte_gym.commands.hooks`).

The checkpoint is read with ``torch.load(..., weights_only=True)``; the reference's parameter
names are mapped to ours (SO-SCOPE's unused VAE encoder is dropped) and the result is written as
``<out>/{scope,scope_plus_plus,so_scope}.safetensors`` + ``.json``, the format of
``baselines/assets``, to pass as ``weights=`` or to copy there::

    forte-gym import-scope --method scope++ scope_plus_plus_model.pth --out runs/scope_ref
"""
from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forte_gym.commands.hooks import hook

    p.add_argument("checkpoint", help="the reference checkpoint (.pth, {'model': state_dict, ...})")
    p.add_argument("--method", choices=hook("scope.methods"), required=True)
    p.add_argument("--out", required=True, help="folder for the .safetensors and .json")


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.hooks import hook

    path = hook("scope.import_reference")(args.checkpoint, args.method, args.out)
    net, meta = hook("scope.load_network")(path, args.method)  # read back: what the predictor will load
    print(f"[import-scope] {args.method}: {net.num_parameters()} parameters from {args.checkpoint} -> {path} "
          f"(+ {path.with_suffix('.json').name}); dropped: {meta.get('dropped') or 'nothing'}", flush=True)
    return 0
