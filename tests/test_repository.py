"""The repository as a release: a README of at most 350 lines, no work-scheduling references
(stop or issue numbers) in the docs, the changelog or the code, and a package that carries
only what a user runs (no training state, under 25 MB)."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEDULING = re.compile(r"\b(stops? \d+|since stop|issues? #?\d+)\b", re.IGNORECASE)


def _tracked(*patterns: str) -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.stdout.split()]


def test_readme_is_a_front_page():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 350


def test_no_stop_or_issue_numbers_in_text_or_code():
    files = _tracked("*.md", "*.py", "Makefile", "setup.py", "baselines/assets/*.json", "forte_gym/assets/*.json")
    files = [p for p in files if p.is_file() and p != Path(__file__).resolve()]  # this file names the pattern
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}" for p in files
            for i, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
            if SCHEDULING.search(line)]
    assert not hits, "\n".join(hits)


def test_the_package_carries_no_training_state():
    pkg = ROOT / "forte_gym"
    assert not list(pkg.rglob("train_state/*")) and not list(pkg.rglob("*_train.safetensors"))
    size = sum(p.stat().st_size for p in _tracked("forte_gym") if p.is_file())
    assert size < 25e6, f"forte_gym/ holds {size / 1e6:.1f} MB"


def test_no_function_over_80_lines():
    import ast

    long = []
    for p in _tracked("forte_gym/*.py", "forte_gym/**/*.py", "policies/*.py", "baselines/*.py", "baselines/**/*.py",
                      "envs/*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 80:
                long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, "\n".join(long)
