"""``forte-gym import-scope``: convert a TempleRAIL reference checkpoint (``.pth``) of SCOPE,
SCOPE++ or SO-SCOPE into our weights format (``baselines/scope/reference.py``).

The checkpoint is read with ``torch.load(..., weights_only=True)``; the reference's parameter
names are mapped to ours (SO-SCOPE's unused VAE encoder is dropped) and the result is written as
``<out>/{scope,scope_plus_plus,so_scope}.safetensors`` + ``.json``, the format of
``baselines/assets``, to pass as ``weights=`` or to copy there::

    forte-gym import-scope --method scope++ scope_plus_plus_model.pth --out runs/scope_ref
"""
from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from baselines.scope.model import METHODS

    p.add_argument("checkpoint", help="the reference checkpoint (.pth, {'model': state_dict, ...})")
    p.add_argument("--method", choices=METHODS, required=True)
    p.add_argument("--out", required=True, help="folder for the .safetensors and .json")


def run(args: argparse.Namespace) -> int:
    from baselines.scope.checkpoint import load_network
    from baselines.scope.reference import import_reference_checkpoint

    path = import_reference_checkpoint(args.checkpoint, args.method, args.out)
    net, meta = load_network(path, args.method)  # read back: what the predictor will load
    print(f"[import-scope] {args.method}: {net.num_parameters()} parameters from {args.checkpoint} -> {path} "
          f"(+ {path.with_suffix('.json').name}); dropped: {meta.get('dropped') or 'nothing'}", flush=True)
    return 0
