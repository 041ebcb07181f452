"""SCOPE, SCOPE++ and SO-SCOPE (baselines/scope): sizes, the re-aligned rollout, sampling,
training, weights and the registry."""
from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from baselines.scope.checkpoint import ScopeWeightsError, load_network, save_network
from baselines.scope.inputs import prepare_inputs
from baselines.scope.model import ConvLSTMCell, ScopeConfig, ScopeNet, SOScopeNet, run_convlstm
from baselines.scope.predictor import ScopePredictor
from baselines.scope.rollout import triangular_rollout
from baselines.scope.train import SCOPE_RECIPES, ScopeTrainConfig, train_scope
from baselines.scope.uncertainty import EntropyTable, fit_entropy_table
from forte_gym.data.windows import TensorWindows
from forte_gym.geometry import transform_points
from forte_gym.mapping.history import History
from forte_gym.prediction.base import Forecast, make_predictor
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.optim import lr_at
from forte_gym.spec import DEFAULT_SENSOR

SMALL = dict(lstm_channels=4, hidden_channels=16, residual_channels=8)  # same structure, fast tests


def _net(method: str, seed: int = 0, small: bool = True):
    """A network of ``method``; ``small``: narrower layers (the published sizes are counted below)."""
    torch.manual_seed(seed)
    cfg = ScopeConfig(method=method, **(SMALL if small else {}))
    return (SOScopeNet(cfg) if method == "so-scope" else ScopeNet(cfg)).eval()


# ------------------------------------------------------------------------------------------
# sizes


@pytest.mark.parametrize("method, params", [("scope", 730_245), ("scope++", 731_269), ("so-scope", 38_177)])
def test_parameter_counts_match_the_published_sizes(method, params):
    """SCOPE ~730 k (the paper), SCOPE++ one more encoder input channel, SO-SCOPE ~38 k."""
    assert _net(method, small=False).num_parameters() == params


@torch.no_grad()
def test_one_step_shapes():
    past = (torch.rand(1, 10, 64, 64) < 0.05).float()
    pred, kl = _net("scope", small=False)(past)
    assert pred.shape == (1, 64, 64) and kl.ndim == 0 and bool(((pred >= 0) & (pred <= 1)).all())
    pred, _ = _net("scope++")(past, torch.zeros(1, 64, 64))
    assert pred.shape == (1, 64, 64)
    with pytest.raises(ValueError, match="static map"):
        _net("scope++")(past)
    pred, kl = _net("so-scope")(past)
    assert pred.shape == (1, 64, 64) and float(kl) == 0.0


@torch.no_grad()
def test_so_scope_starts_from_the_occupancy_prior():
    """An untrained SO-SCOPE predicts about the data's occupied-cell rate (2.7 %) everywhere, not
    0.5: its read-out bias is the prior logit, so training does not first spend its steps there."""
    from baselines.scope.model import OCCUPANCY_PRIOR_LOGIT

    net = _net("so-scope", small=False)
    assert float(net.head.bias) == pytest.approx(OCCUPANCY_PRIOR_LOGIT)
    pred, _ = net(torch.zeros(4, 10, 64, 64))
    assert 0.01 < float(pred.mean()) < 0.06 and float(pred.max()) < 0.1


# ------------------------------------------------------------------------------------------
# the rollout


def naive_rollout(net, aligned: torch.Tensor, static: torch.Tensor | None = None) -> torch.Tensor:
    """The published decoder, one horizon at a time: roll T times over the sliding window aligned
    to F^_{t+T} (fresh ConvLSTM state each pass); deterministic networks only. -> (B, tau, H, W)."""
    out = []
    for t in range(aligned.shape[1]):
        window = aligned[:, t]
        st = None if static is None else static[:, t]
        for _ in range(t + 1):
            pred, _ = net(window, st)
            window = torch.cat([window[:, 1:], pred[:, None]], 1)
        out.append(pred)
    return torch.stack(out, 1)


def test_triangular_rollout_equals_the_published_loop_for_so_scope():
    """55 passes in a triangular batch with the shared past-frame states = the per-horizon loop."""
    net = _net("so-scope")
    aligned = (torch.rand(2, 4, 5, 16, 16, generator=torch.Generator().manual_seed(1)) < 0.2).float()
    with torch.no_grad():
        expect = naive_rollout(net, aligned)
    got = triangular_rollout(net, aligned, n_samples=3)
    assert got.shape == (2, 3, 4, 16, 16)
    torch.testing.assert_close(got, expect[:, None].expand_as(got), atol=1e-5, rtol=0)


def test_triangular_rollout_equals_the_published_loop_for_deterministic_scope_plus_plus():
    """With sigma -> 0 SCOPE++ is deterministic: every sample equals the published loop."""
    net = _net("scope++")
    with torch.no_grad():
        net.encoder.log_sigma.weight.zero_()
        net.encoder.log_sigma.bias.fill_(-40.0)
    g = torch.Generator().manual_seed(2)
    aligned = (torch.rand(1, 3, 4, 16, 16, generator=g) < 0.2).float()
    static = (torch.rand(1, 3, 16, 16, generator=g) < 0.1).float()
    with torch.no_grad():
        expect = naive_rollout(net, aligned, static)
    got = triangular_rollout(net, aligned, 2, torch.Generator().manual_seed(0), static)
    torch.testing.assert_close(got, expect[:, None].expand_as(got), atol=1e-5, rtol=0)


class CopyLastStandIn:
    """A one-step 'network' that predicts its last input frame: h = x, next OGM = h."""

    def __init__(self) -> None:
        cell = ConvLSTMCell(1, 1)
        cell.forward = lambda x, state: (x, state[1])  # type: ignore[method-assign]
        self.convlstm = cell

    def next_ogm(self, h, static, n_draws, generator):
        return h[:, 0:1].expand(-1, n_draws, -1, -1)


def wall_history(wall_x: float = 4.0, v: float = 0.5, dt: float = 0.1) -> History:
    """10 scans of a robot driving at v along +x (yaw 0) toward a straight wall x = wall_x."""
    poses = np.array([[v * dt * i, 0.0, 0.0] for i in range(10)])
    a = DEFAULT_SENSOR.angles
    with np.errstate(divide="ignore"):
        ranges = np.where(np.cos(a) > 1e-6, (wall_x - poses[:, :1]) / np.cos(a), np.inf)
    ranges = np.where(ranges < DEFAULT_SENSOR.max_range, ranges, DEFAULT_SENSOR.max_range)
    return History(scans=ranges.astype(np.float32), poses=poses, velocities=np.tile([v, 0.0], (10, 1)), dt=dt)


def test_realigned_rollout_keeps_a_static_wall_in_place_in_the_world():
    """Known answer: step k is in its own frame F^_{t+k} (x_t + 0.05 k m); brought back to the
    world, the copied wall stays at x = 4 m, while in the grid it comes 0.05 m closer per step."""
    hist = wall_history()
    inp = prepare_inputs(hist, 10, with_static=False)
    fc = triangular_rollout(CopyLastStandIn(), torch.from_numpy(inp.aligned)[None], 1)[0, 0].numpy()
    np.testing.assert_allclose(inp.frames[:, 0], 0.45 + 0.05 * np.arange(1, 11), atol=1e-9)
    rows = []
    for k in range(10):
        i, j = np.nonzero(fc[k] > 0.5)
        assert len(i) > 20, f"step {k + 1}: the wall is missing"
        centres = np.stack([(i + 0.5) * 0.1, (j + 0.5) * 0.1 - 3.2], 1)
        world = transform_points(inp.frames[k], centres)
        assert np.abs(world[:, 0] - 4.0).max() <= 0.1, f"step {k + 1}: wall at x {world[:, 0].min():.2f}..{world[:, 0].max():.2f}"
        rows.append(np.median(i))
    assert rows[0] - rows[-1] >= 3  # 0.45 m closer after 9 steps: re-aligned, not frozen


def test_sampling_is_reproducible_with_a_generator():
    pred = ScopePredictor("scope", net=_net("scope"), tau=2)
    hist = wall_history()
    a = pred.forecast(hist, 2, torch.Generator().manual_seed(7))
    b = pred.forecast(hist, 2, torch.Generator().manual_seed(7))
    c = pred.forecast(hist, 2, torch.Generator().manual_seed(8))
    assert isinstance(a, Forecast) and a.probs.shape == (2, 64, 64) and a.frames.shape == (2, 3) and a.n_samples == 2
    np.testing.assert_array_equal(a.probs, b.probs)
    assert not np.array_equal(a.probs, c.probs)


def test_so_scope_forecast_carries_the_entropy_lookup():
    pred = ScopePredictor("so-scope", net=_net("so-scope"), tau=3)
    f = pred.forecast(wall_history(), n_samples=8)
    assert f.n_samples == 1 and f.info["entropy"].shape == (3, 64, 64)
    assert float(f.info["entropy"].min()) >= 0.0 and float(f.info["entropy"].max()) <= 1.0


def test_entropy_table_known_answer():
    """Cells predicted at 0.95 that are occupied half of the time carry 1 bit; p = 0.02 never occupied: 0."""
    pred = np.zeros((2, 1, 2, 2))
    pred[:, :, 0] = 0.95
    pred[:, :, 1] = 0.02
    truth = np.zeros_like(pred)
    truth[0, :, 0] = 1.0
    table = fit_entropy_table(pred, truth)
    assert table.shape == (1, 15) and table[0, 14] == pytest.approx(1.0) and table[0, 0] == pytest.approx(0.0, abs=1e-9)
    ent = EntropyTable(table).lookup(pred[0])
    np.testing.assert_allclose(ent[0], [[1.0, 1.0], [0.0, 0.0]], atol=1e-6)


# ------------------------------------------------------------------------------------------
# training and weights


def _tiny_windows() -> TensorWindows:
    return synthetic_windows(24, size=16, seed=3)


def _train(tmp_path, method: str, steps: int, teacher: str = "", init: str = "", out: str = "") -> tuple:
    """Train the small ``method`` network on tiny synthetic windows; (weights, per-step losses)."""
    cfg = ScopeTrainConfig(method=method, out=str(tmp_path / (out or method)), minutes=5.0, max_steps=steps, batch=8,
                           lr=3e-3, warmup_steps=1, bf16=False, teacher=teacher, init=init, val_windows=4,
                           val_every_s=1e9, log_every=1, progress=False)
    ds = _tiny_windows()
    path = train_scope(cfg, ds, ds, None, model_cfg=ScopeConfig(method=method, **SMALL))
    rows = list(csv.DictReader(open(tmp_path / (out or method) / f"{method}_log.csv")))
    return path, [float(r["loss"]) for r in rows]


def test_the_published_recipe_is_the_default_of_train_scope():
    # TempleRAIL's train.py: Adam, weight decay 1e-3, lr 1e-4 held, batch 128, 50 epochs, float32
    d = ScopeTrainConfig()
    assert (d.recipe, d.lr, d.lr_schedule, d.warmup_steps, d.batch, d.epochs, d.weight_decay, d.ema_decay, d.bf16) == (
        "reference", 1e-4, "constant", 0, 128, 50, 1e-3, 0.0, False)
    assert ScopeTrainConfig.from_recipe("reference") == d
    ours = ScopeTrainConfig.from_recipe("project", lr=None, batch=32)  # None keeps the recipe's value
    assert (ours.lr, ours.lr_schedule, ours.batch, ours.ema_decay, ours.bf16) == (1e-3, "cosine", 32, 0.995, True)
    assert set(SCOPE_RECIPES) == {"reference", "project"}
    with pytest.raises(ValueError, match="recipe"):
        ScopeTrainConfig.from_recipe("adamw")
    # 50 epochs over 1,000 windows at batch 128: 8 steps an epoch; an explicit step cap wins
    assert d.step_cap(1000) == 400 and ScopeTrainConfig(max_steps=7).step_cap(1000) == 7
    assert ScopeTrainConfig.from_recipe("project").step_cap(1000) == 0  # budget only


def test_held_and_cosine_learning_rates():
    assert [lr_at(s, s / 100, 1e-4, 0, schedule="constant") for s in (0, 50, 99)] == [1e-4] * 3
    assert lr_at(0, 0.0, 1e-3, 20) == pytest.approx(1e-3 / 20)  # warm-up
    assert lr_at(50, 1.0, 1e-3, 20) == pytest.approx(1e-4)  # cosine down to lr / 10
    with pytest.raises(ValueError, match="schedule"):
        lr_at(0, 0.0, 1e-3, 0, schedule="step")


def test_reference_recipe_trains_epochs_at_a_held_rate_and_exports_the_trained_weights(tmp_path):
    cfg = ScopeTrainConfig.from_recipe("reference", method="scope", out=str(tmp_path / "ref"), minutes=5.0, batch=8,
                                       epochs=2, val_windows=4, val_every_s=1e9, log_every=1, progress=False)
    path = train_scope(cfg, _tiny_windows(), _tiny_windows(), None, model_cfg=ScopeConfig(method="scope", **SMALL))
    rows = list(csv.DictReader(open(tmp_path / "ref" / "scope_log.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 7))  # 2 epochs x ceil(24 / 8) steps
    assert {float(r["lr"]) for r in rows} == {1e-4}
    net, meta = load_network(path, "scope")
    assert meta["steps"] == 6 and meta["train_config"]["recipe"] == "reference"
    trained = {k[6:]: v for k, v in load_file(tmp_path / "ref" / "scope_train.safetensors").items() if k.startswith("model.")}
    for k, v in net.state_dict().items():  # no EMA: the exported weights are the last step's
        torch.testing.assert_close(v, trained[k], rtol=0, atol=0)


def test_tiny_training_lowers_the_loss_and_weights_round_trip(tmp_path):
    path, losses = _train(tmp_path, "scope", 12)
    assert np.mean(losses[-3:]) < 0.85 * np.mean(losses[:3])
    net, meta = load_network(path, "scope")
    assert meta["steps"] == 12 and meta["params"] == ScopeNet(ScopeConfig(**SMALL)).num_parameters()
    past = _tiny_windows().get_batch(np.arange(2))["past_ogm"]
    ref = ScopeNet(net.cfg)
    ref.load_state_dict(net.state_dict())
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    with torch.no_grad():
        torch.testing.assert_close(net(past, None, g())[0], ref.eval()(past, None, g())[0])
    # SO-SCOPE distilled from it
    so_path, so_losses = _train(tmp_path, "so-scope", 6, teacher=str(path))
    assert so_losses[-1] < so_losses[0]
    assert load_network(so_path, "so-scope")[0].cfg.lstm_channels == SMALL["lstm_channels"]


def test_fine_tune_starts_from_init_and_records_it(tmp_path):
    path, losses = _train(tmp_path, "scope", 12)
    _, ft_losses = _train(tmp_path, "scope", 1, init=str(path), out="ft")
    assert ft_losses[0] < losses[0]  # starts where the first run ended, not from scratch
    _, meta = load_network(tmp_path / "ft" / "scope.safetensors", "scope")
    assert meta["init"]["weights"] == str(path) and meta["init"]["steps"] == 12
    with pytest.raises(ScopeWeightsError):
        _train(tmp_path, "scope++", 1, init=str(path), out="bad")  # another method's weights


def test_registry_strict_kwargs_and_weight_errors_name_the_file(tmp_path):
    with pytest.raises(TypeError):
        make_predictor("scope", no_such_option=1)
    missing = tmp_path / "nothing.safetensors"
    with pytest.raises(ScopeWeightsError, match="nothing.safetensors"):
        make_predictor("so-scope", weights=missing)
    net = _net("so-scope")
    with torch.no_grad():
        net.head.bias.fill_(float("nan"))
    bad = save_network(net, tmp_path / "bad.safetensors")
    with pytest.raises(ScopeWeightsError, match=r"bad\.safetensors.*head\.bias"):
        make_predictor("so-scope", weights=bad)
    good = save_network(_net("so-scope"), tmp_path / "good.safetensors")
    with pytest.raises(ScopeWeightsError, match="not 'scope'"):
        make_predictor("scope", weights=good)
    p = make_predictor("so-scope", weights=good, tau=6)
    assert p.name == "so-scope" and p.tau == 6


def test_run_convlstm_continues_from_a_state():
    """Carrying the state over a split sequence equals one run over the whole sequence."""
    cell = ConvLSTMCell(1, 4)
    x = torch.rand(2, 6, 8, 8)
    with torch.no_grad():
        whole = run_convlstm(cell, x)
        split = run_convlstm(cell, x[:, 3:], run_convlstm(cell, x[:, :3]))
    torch.testing.assert_close(whole[0], split[0])


@pytest.mark.parametrize("method", ["scope", "scope++", "so-scope"])
def test_shipped_weights_load_with_their_training_record(method):
    """The default weights (baselines/assets) load, are finite, have the published sizes and say
    how they were trained; SO-SCOPE's carry its entropy table."""
    p = make_predictor(method)
    assert p.net.num_parameters() == {"scope": 730_245, "scope++": 731_269, "so-scope": 38_177}[method]
    assert p.meta["command"].startswith(f"forte-gym train-scope --method {method}") and p.meta["steps"] > 0
    if method == "so-scope":
        assert np.asarray(p.meta["entropy_table"]).shape == (10, 15)
