"""forte-gym bench ldm: layouts parse, and the command prints one row per layout."""
from __future__ import annotations

import pytest

from forte_gym.commands.bench.ldm import parse_layout


def test_layouts_parse_to_threads_and_mode():
    assert parse_layout("1") == (1, False)
    assert parse_layout(" 2 ") == (2, False)
    assert parse_layout("2p") == (2, True)
    assert parse_layout("4P") == (4, True)
    for bad in ("0", "p", "-1p", "two"):
        with pytest.raises(SystemExit, match="layout"):
            parse_layout(bad)


def test_bench_ldm_prints_a_row_per_layout(capsys):
    from forte_gym.cli import main

    assert main(["bench", "ldm", "--layouts", "1,2p", "--calls", "1", "--warmup", "0", "--inputs", "1",
                 "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "N_s = 2" in out
    assert "| shipped (2) | 1 intra-op thread |" in out and "| shipped (2) | 2 sample groups x 1 thread |" in out


def test_bench_ldm_times_every_weights_file_in_every_layout(capsys):
    from forte_gym.cli import main
    from forte_gym.prediction.ldm.checkpoint import DEFAULT_WEIGHTS

    w = str(DEFAULT_WEIGHTS)
    assert main(["bench", "ldm", "--layouts", "1,2", "--weights", f"{w},{w}", "--calls", "1", "--warmup", "0",
                 "--inputs", "1", "--samples", "2"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith(f"| {w} (2) |")]
    assert len(rows) == 4


@pytest.mark.slow  # compiles the shipped networks (half a minute to a minute on 2 cores)
def test_bench_ldm_compile_adds_a_compiled_row_per_intra_op_layout(capsys):
    """--compile times each intra-op layout compiled beside its eager row (the sample-group
    layout has none) and prints the compiling first call apart, never among the timed calls."""
    from forte_gym.cli import main

    assert main(["bench", "ldm", "--layouts", "1,2p", "--compile", "--calls", "1", "--warmup", "0", "--inputs", "1",
                 "--samples", "2"]) == 0
    out = capsys.readouterr().out
    rows = [r for r in out.splitlines() if r.startswith("| shipped (2) |")]
    assert [r.split("|")[2].strip() for r in rows] == ["1 intra-op thread", "1 intra-op thread, compiled",
                                                       "2 sample groups x 1 thread"]
    assert "(compiled, 1 thread: the first call, which compiles, took" in out
