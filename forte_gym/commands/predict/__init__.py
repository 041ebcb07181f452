"""The two modes of ``forte-gym predict-bench``: :mod:`.dataset` (a dataset split, the paper's
Fig. 4) and :mod:`.closed_loop` (simulated drives against the oracle)."""
