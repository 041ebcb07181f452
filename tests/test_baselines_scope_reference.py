"""SCOPE-family networks against the published module structure (TempleRAIL ``model.py``):
the residual block's skip, the shipped weights in a reference-structured network, and
``forte-gym import-scope`` on checkpoints named as the reference names its parameters."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from baselines.scope.checkpoint import DEFAULT_WEIGHTS, ScopeWeightsError, load_network
from baselines.scope.model import Residual, ScopeConfig, ScopeNet, SOScopeNet
from baselines.scope.reference import (
    import_reference_checkpoint,
    ours_to_reference,
    reference_to_ours,
)
from forte_gym.cli import main as cli_main

# ------------------------------------------------------------------------------------------
# a network with the reference's module names and its in-place ReLUs (built from the published
# description: 128 hidden channels, 64 residual channels, 2 residual layers, latent (2, 16, 16))


class RefCell(nn.Module):
    def __init__(self, cin: int, hid: int) -> None:
        super().__init__()
        self.hid = hid
        self.conv = nn.Conv2d(cin + hid, 4 * hid, 3, padding=1)

    def forward(self, x, h, c):
        i, f, o, g = torch.split(self.conv(torch.cat([x, h], 1)), self.hid, 1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c


class RefResidual(nn.Module):
    def __init__(self, ch: int = 128, inner: int = 64) -> None:
        super().__init__()
        self._block = nn.Sequential(nn.ReLU(True), nn.Conv2d(ch, inner, 3, 1, 1, bias=False), nn.BatchNorm2d(inner),
                                    nn.ReLU(True), nn.Conv2d(inner, ch, 1, 1, bias=False), nn.BatchNorm2d(ch))

    def forward(self, x):
        return x + self._block(x)  # the in-place ReLU has already turned x into relu(x)


class RefStack(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self._layers = nn.ModuleList([RefResidual(), RefResidual()])

    def forward(self, x):
        for layer in self._layers:
            x = layer(x)
        return F.relu(x)


class RefEncoder(nn.Module):
    def __init__(self, cin: int) -> None:
        super().__init__()
        self._conv_1 = nn.Sequential(nn.Conv2d(cin, 64, 4, 2, 1), nn.BatchNorm2d(64), nn.ReLU(True))
        self._conv_2 = nn.Sequential(nn.Conv2d(64, 128, 4, 2, 1), nn.BatchNorm2d(128))
        self._residual_stack = RefStack()

    def forward(self, x):
        return self._residual_stack(self._conv_2(self._conv_1(x)))


class RefVAEEncoder(nn.Module):
    def __init__(self, cin: int) -> None:
        super().__init__()
        self._encoder = RefEncoder(cin)
        self._encoder_z_mu = nn.Conv2d(128, 2, 1)
        self._encoder_z_log_sd = nn.Conv2d(128, 2, 1)

    def forward(self, x):
        e = self._encoder(x)
        return self._encoder_z_mu(e), self._encoder_z_log_sd(e)


class RefDecoder(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self._residual_stack = RefStack()
        self._conv_trans_2 = nn.Sequential(nn.ReLU(True), nn.ConvTranspose2d(128, 64, 4, 2, 1), nn.BatchNorm2d(64),
                                           nn.ReLU(True))
        self._conv_trans_1 = nn.Sequential(nn.ConvTranspose2d(64, 64, 4, 2, 1), nn.BatchNorm2d(64), nn.ReLU(True),
                                           nn.Conv2d(64, 1, 3, 1, 1), nn.Sigmoid())

    def forward(self, x):
        return self._conv_trans_1(self._conv_trans_2(self._residual_stack(x)))


def _ref_motion(cell: RefCell, x: torch.Tensor) -> torch.Tensor:
    h = c = x.new_zeros(x.shape[0], 32, 64, 64)
    for t in range(x.shape[1]):
        h, c = cell(x[:, t : t + 1], h, c)
    return h


class RefScope(nn.Module):
    """The reference ``scope`` (static=False) / ``scope_plus_plus`` (static=True), with the latent
    noise passed in (the reference draws it inside ``vae_reparameterize``)."""

    def __init__(self, static: bool) -> None:
        super().__init__()
        self.static = static
        self._convlstm = RefCell(1, 32)
        self._encoder = RefVAEEncoder(32 + int(static))
        self._decoder_z_mu = nn.ConvTranspose2d(2, 128, 1, 1)
        self._decoder = RefDecoder()

    def forward(self, x, x_map, eps):
        h = _ref_motion(self._convlstm, x)
        enc_in = torch.cat([h, x_map[:, None]], 1) if self.static else h
        mu, log_sd = self._encoder(enc_in)
        z = mu + torch.exp(log_sd) * eps
        return self._decoder(self._decoder_z_mu(z))[:, 0]


class RefSoScope(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self._convlstm = RefCell(1, 32)
        self._pred_conv = nn.Sequential(nn.Conv2d(32, 1, 1, 1), nn.Sigmoid())
        self._encoder = RefVAEEncoder(32)  # built, never used

    def forward(self, x):
        return self._pred_conv(_ref_motion(self._convlstm, x))[:, 0]


def _randomize_bn(module: nn.Module, seed: int) -> None:
    """Non-trivial running statistics and affine parameters in every BatchNorm."""
    g = torch.Generator().manual_seed(seed)
    for m in module.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.copy_(0.3 * torch.randn(m.num_features, generator=g))
            m.running_var.copy_(0.5 + torch.rand(m.num_features, generator=g))
            m.weight.data.copy_(1 + 0.2 * torch.randn(m.num_features, generator=g))
            m.bias.data.copy_(0.2 * torch.randn(m.num_features, generator=g))


def _inputs(seed: int = 0, b: int = 2):
    g = torch.Generator().manual_seed(seed)
    past = (torch.rand(b, 10, 64, 64, generator=g) < 0.05).float()
    static = (torch.rand(b, 64, 64, generator=g) < 0.05).float()
    eps = torch.randn(b, 2, 16, 16, generator=g)
    return past, static, eps


@torch.no_grad()
def _ours(net: ScopeNet, past, static, eps):
    mu, log_sigma = net.latent_posterior(net.motion_features(past), static if net.cfg.static_map else None)
    return net.decode(mu + torch.exp(log_sigma) * eps)


# ------------------------------------------------------------------------------------------
# item 1: the residual block


@torch.no_grad()
def test_residual_skip_adds_relu_of_the_input():
    """With the inner convolutions zeroed the block's branch is the last BN's bias b, so the
    block gives relu(x) + b: -1.5 -> 0 + 0.25, 2 -> 2.25 (the old x + branch gave -1.25)."""
    blk = Residual(channels=2, inner=3).eval()
    for m in blk.block:
        if isinstance(m, nn.Conv2d):
            m.weight.zero_()
    blk.block[5].bias.fill_(0.25)
    x = torch.tensor([-1.5, 2.0]).reshape(1, 2, 1, 1).expand(1, 2, 2, 2).clone()
    out = blk(x)
    np.testing.assert_allclose(out[0, :, 0, 0].numpy(), [0.25, 2.25])
    assert float(x.min()) == -1.5  # the input is left as it was (no in-place ReLU)


@torch.no_grad()
def test_residual_equals_the_reference_block_with_in_place_relu():
    torch.manual_seed(0)
    ref = RefResidual(8, 4).eval()
    _randomize_bn(ref, 1)
    ours = Residual(8, 4).eval()
    ours.load_state_dict({k.replace("_block", "block"): v for k, v in ref.state_dict().items()})
    x = torch.randn(2, 8, 5, 5)
    assert (x < 0).any()
    np.testing.assert_allclose(ours(x).numpy(), ref(x.clone()).numpy(), atol=1e-6)


def test_residual_gradient_matches_the_reference():
    torch.manual_seed(0)
    ref = RefResidual(4, 3).train()
    ours = Residual(4, 3).train()
    ours.load_state_dict({k.replace("_block", "block"): v for k, v in ref.state_dict().items()})
    x1 = torch.randn(2, 4, 3, 3, requires_grad=True)
    x2 = x1.detach().clone().requires_grad_(True)
    (ref(x1 * 1.0) ** 2).sum().backward()  # * 1.0: the in-place ReLU needs a non-leaf input
    (ours(x2) ** 2).sum().backward()
    np.testing.assert_allclose(x2.grad.numpy(), x1.grad.numpy(), atol=1e-5)


# ------------------------------------------------------------------------------------------
# the shipped weights in the reference's network


@pytest.mark.parametrize("method", ["scope", "scope++"])
@torch.no_grad()
def test_shipped_weights_give_the_reference_networks_outputs(method):
    """Our corrected module on the shipped weights == the reference-structured module on the
    same weights (loaded strictly through the name mapping), max |diff| < 1e-4."""
    net, _ = load_network(DEFAULT_WEIGHTS[method], method)
    ref = RefScope(static=method == "scope++").eval()
    ref.load_state_dict(ours_to_reference(net.state_dict(), method), strict=True)
    past, static, eps = _inputs(3)
    diff = (_ours(net, past, static, eps) - ref(past, static, eps)).abs().max()
    assert float(diff) < 1e-4


@torch.no_grad()
def test_shipped_so_scope_gives_the_reference_networks_outputs():
    net, _ = load_network(DEFAULT_WEIGHTS["so-scope"], "so-scope")
    ref = RefSoScope().eval()
    ref_state = ours_to_reference(net.state_dict(), "so-scope")
    missing, unexpected = ref.load_state_dict(ref_state, strict=False)
    assert all(k.startswith("_encoder.") for k in missing) and not unexpected
    past, _, _ = _inputs(4)
    assert float((net(past)[0] - ref(past)).abs().max()) < 1e-5


# ------------------------------------------------------------------------------------------
# item 5: import-scope


def _save_reference_checkpoint(model: nn.Module, path, dataparallel: bool = False) -> None:
    state = model.state_dict()
    if dataparallel:
        state = {"module." + k: v for k, v in state.items()}
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    torch.save({"model": state, "optimizer": opt.state_dict(), "epoch": 40}, path)


@pytest.mark.parametrize("method", ["scope", "scope++"])
@torch.no_grad()
def test_import_scope_gives_the_reference_networks_outputs(tmp_path, method):
    torch.manual_seed(1)
    ref = RefScope(static=method == "scope++").eval()
    _randomize_bn(ref, 2)
    ckpt = tmp_path / "ref.pth"
    _save_reference_checkpoint(ref, ckpt, dataparallel=method == "scope")
    assert cli_main(["import-scope", "--method", method, str(ckpt), "--out", str(tmp_path / "out")]) == 0
    weights = tmp_path / "out" / DEFAULT_WEIGHTS[method].name
    net, meta = load_network(weights, method)
    assert json.loads(weights.with_suffix(".json").read_text())["config"] == ScopeConfig(method=method).to_dict()
    assert meta["imported_from"] == str(ckpt) and meta["dropped_tensors"] == 0
    past, static, eps = _inputs(5)
    np.testing.assert_array_equal(_ours(net, past, static, eps).numpy(), ref(past, static, eps).numpy())


@torch.no_grad()
def test_import_so_scope_drops_the_unused_encoder(tmp_path):
    torch.manual_seed(2)
    ref = RefSoScope().eval()
    ckpt = tmp_path / "so_scope_model.pth"
    _save_reference_checkpoint(ref, ckpt)
    path = import_reference_checkpoint(ckpt, "so-scope", tmp_path / "out")
    net, meta = load_network(path, "so-scope")
    assert isinstance(net, SOScopeNet) and meta["dropped"] == ["_encoder"] and meta["dropped_tensors"] > 0
    past, _, _ = _inputs(6)
    np.testing.assert_array_equal(net(past)[0].numpy(), ref(past).numpy())


def test_mapping_round_trips_and_rejects_foreign_names():
    for method in ("scope", "scope++", "so-scope"):
        net = ScopeNet(ScopeConfig(method=method)) if method != "so-scope" else SOScopeNet()
        sd = net.state_dict()
        back, dropped = reference_to_ours(ours_to_reference(sd, method), method)
        assert set(back) == set(sd) and not dropped
    with pytest.raises(ScopeWeightsError, match="not those of the reference scope network"):
        reference_to_ours({"_convlstm.conv.weight": torch.zeros(1), "fc.weight": torch.zeros(1)}, "scope")


def test_import_rejects_a_checkpoint_of_another_shape(tmp_path):
    ref = RefScope(static=True)
    ckpt = tmp_path / "pp.pth"
    _save_reference_checkpoint(ref, ckpt)
    with pytest.raises(ScopeWeightsError, match="does not fit the published scope network"):
        import_reference_checkpoint(ckpt, "scope", tmp_path / "out")  # 33 encoder input channels, not 32
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(ScopeWeightsError, match="weights_only=True"):
        import_reference_checkpoint(tmp_path / "junk.pth", "scope", tmp_path / "out")
