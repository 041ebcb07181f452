"""``forte-gym bench soak``: a tiny run reports memory per block and judges the growth."""
from __future__ import annotations


def test_soak_reports_memory_per_block(capfd):
    from forte_gym.cli import main
    from forte_gym.commands.bench.soak import resident_mb

    assert 1.0 < resident_mb() < 1e5
    rc = main(["bench", "soak", "--episodes", "4", "--every", "2", "--warmup", "2", "--max-steps", "3",
               "--ids", "ForteCorridor-v0", "--tolerance-mb", "1000"])
    out = capfd.readouterr().out
    assert rc == 0
    rows = [ln.split() for ln in out.splitlines() if ln.strip()[:1].isdigit()]
    assert [r[0] for r in rows] == ["2", "4"] and rows[0][3] == "+0.00"
    assert "RSS growth after warm-up" in out and "within 1000.0 MB" in out
    # the judgement: growth above the tolerance exits 1 (a tolerance below any growth)
    rc = main(["bench", "soak", "--episodes", "2", "--every", "1", "--warmup", "1", "--max-steps", "2",
               "--ids", "ForteCorridor-v0", "--tolerance-mb", "-1"])
    assert rc == 1 and "over -1.0 MB" in capfd.readouterr().out
