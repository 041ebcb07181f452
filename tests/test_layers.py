"""The packages' imports run one way: every import (module level and lazy, inside functions) of
every module under forte_gym/, envs/, policies/ and baselines/ is read with ``ast``.

Layers, lowest first (a module may import its own layer and the ones below it):

    core        forte_gym (the package: env registration), forte_gym.config, .spec, .geometry,
                .threads, .registration, .rollout
    sim         forte_gym.sim: the pymunk world, robot, crowds, LiDAR
    envs        the Gymnasium environments (on the simulator)
    mapping     forte_gym.mapping: OGMs, alignment, static map, grid transforms
    data        forte_gym.data: datasets and their collection (drives the envs by id)
    metrics     forte_gym.metrics: prediction, navigation, calibration and failure metrics
    prediction  forte_gym.prediction: the predictors (the LDM's evaluation reads the metrics)
    planning    forte_gym.planning: TSR, DWA, TEB-like, MPPI, lattice
    policies    the navigation methods and their registry (FORTE reads the calibration metrics)
    baselines   SCOPE family, HEIGHT-style agent (registered through entry points)
    commands    forte_gym.commands: the subcommands (reach the baselines through entry points)
    cli         forte_gym.cli (imports the subcommands by module name, lazily)

and ``forte_gym`` never imports ``baselines`` (not even by a module-name string): the
baselines contribute their methods, predictors and command hooks through entry points.

Cycles: none among modules, a package ``__init__``'s re-exports of its own submodules
included (so no submodule reads a name from its package's ``__init__``).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("forte_gym", "envs", "policies", "baselines")
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("core", ("forte_gym", "forte_gym.config", "forte_gym.spec", "forte_gym.geometry", "forte_gym.threads",
              "forte_gym.registration", "forte_gym.rollout")),
    ("sim", ("forte_gym.sim",)),
    ("envs", ("envs",)),
    ("mapping", ("forte_gym.mapping",)),
    ("data", ("forte_gym.data",)),
    ("metrics", ("forte_gym.metrics",)),
    ("prediction", ("forte_gym.prediction",)),
    ("planning", ("forte_gym.planning",)),
    ("policies", ("policies",)),
    ("baselines", ("baselines",)),
    ("commands", ("forte_gym.commands",)),
    ("cli", ("forte_gym.cli",)),
]
IMPORTERS = ("import_module", "__import__")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _resolve(name: str) -> str | None:
    """The module of ours that importing ``name`` (a module or a name in one) runs, if any."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> list[tuple[str, int, str]]:
    """(imported module of ours, line, how) of every import in ``module``, lazy ones included."""
    path = MODULES[module]
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        how = "import"
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                here = module.split(".") if is_pkg else module.split(".")[:-1]
                here = here[: len(here) - node.level + 1]
                base = ".".join(here + ([node.module] if node.module else []))
            names = [f"{base}.{a.name}" for a in node.names]  # a submodule, else a name in ``base``
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and getattr(node.func, "attr", getattr(node.func, "id", None)) in IMPORTERS):
            names, how = [node.args[0].value], "import by name"
        targets = {_resolve(n) for n in names if n.split(".")[0] in PACKAGES}
        out += [(t, node.lineno, how) for t in sorted(targets - {None, module})]
    return out


EDGES = {m: _imports(m) for m in MODULES}


def _layer(module: str) -> int:
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (best is None or len(p) > best[1]):
                best = (i, len(p))
    assert best is not None, f"{module} is in no layer: add it to LAYERS"
    return best[0]


def _where(module: str, line: int) -> str:
    return f"{MODULES[module].relative_to(ROOT)}:{line}"


def test_every_module_is_in_a_layer():
    for m in MODULES:
        _layer(m)


def test_forte_gym_never_imports_baselines():
    bad = [f"{_where(m, line)} {how} {t}" for m, es in EDGES.items() if m.split(".")[0] == "forte_gym"
           for t, line, how in es if t.split(".")[0] == "baselines"]
    assert not bad, "forte_gym reaches the baselines only through entry points:\n" + "\n".join(bad)


def test_no_import_runs_up_the_layers():
    bad = [f"{_where(m, line)}: {m} ({LAYERS[_layer(m)][0]}) -> {t} ({LAYERS[_layer(t)][0]})"
           for m, es in EDGES.items() for t, line, _ in es if _layer(t) > _layer(m)]
    assert not bad, "imports from a lower layer to a higher one:\n" + "\n".join(sorted(bad))


def test_no_import_cycle():
    graph = {m: sorted({t for t, _, _ in es}) for m, es in EDGES.items()}
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                cycles.append(path[path.index(t):] + [t])
            elif t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("src, expected", [
    ("from forte_gym.commands.hooks import hook", "forte_gym.commands.hooks"),
    ("from forte_gym.mapping import transform_grids", "forte_gym.mapping"),
    ("import importlib\nimportlib.import_module('baselines.scope.train')", "baselines.scope.train"),
])
def test_the_reader_sees_each_kind_of_import(tmp_path, monkeypatch, src, expected):
    monkeypatch.setitem(MODULES, "forte_gym._probe", tmp_path / "probe.py")
    (tmp_path / "probe.py").write_text(f"def f():\n    {src.replace(chr(10), chr(10) + '    ')}\n")
    assert [t for t, _, _ in _imports("forte_gym._probe")] == [expected]
