"""The SCOPE family of OGM predictors (Xie & Dames): SCOPE (the former SOGMP), SCOPE++ and
SO-SCOPE, after TempleRAIL's published code.

- ``model.py``: the networks (ConvLSTM, VAE prediction encoder, decoder; SO-SCOPE's head)
- ``rollout.py``: the re-aligned autoregressive 10-step forecast as one triangular batch
- ``inputs.py``: per-horizon aligned past scans and SCOPE++'s static maps from a History
- ``uncertainty.py``: SO-SCOPE's per-probability entropy tables
- ``predictor.py``: ``ScopePredictor`` behind the Predictor interface (registered as
  ``scope``, ``scope++``, ``so-scope`` in ``forte_gym.prediction.base.PREDICTOR_REGISTRY``)
- ``checkpoint.py``: safetensors + JSON weights; ``train.py``: training (``forte-gym train-scope``)
"""
