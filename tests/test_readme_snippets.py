"""README code that users copy must run cleanly (no warnings)."""
from __future__ import annotations

import re
import warnings
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_block(containing: str) -> str:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    return next(b for b in blocks if containing in b)


def test_environments_snippet_runs_without_warnings():
    """The Environments snippet (incl. SB3's RescaleAction) triggers no Gymnasium warning, in
    particular not Box's float32 precision warning."""
    code = _python_block("RescaleAction")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ns: dict = {}
        exec(compile(code, str(README), "exec"), ns)
    assert str(ns["sb3_env"].action_space.dtype) == "float32"
