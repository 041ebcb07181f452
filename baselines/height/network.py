"""HEIGHT's network as an SB3 features extractor (CrowdNav_HEIGHT
``training/networks/selfAttn_srnn_merge_lidar.py``, ``selfAttn_srnn_merge.py``,
``network_utils.py: EndRNNLidar``).

Branches, with HEIGHT's sizes (B = batch, N = max_humans):

- ``robot_embed``: robot node (B, 5) -> Linear 64, ReLU;
- ``lidar_embed``: obstacles (B, n_rays) -> Conv1d 1->16 k10 s2, then three Conv1d k5 s2 to 32
  channels (ReLU), flatten (32 x 8 = 256 for 180 rays), Linear 64, ReLU;
- human-human self-attention (``SpatialEdgeSelfAttn``): humans (B, N, 4) -> Linear 128, ReLU;
  q, k, v Linear 128; 8-head attention (dim 128) over the valid humans; ``spatial_linear``
  Linear 64, ReLU (the human embeddings);
- robot-human attention (``EdgeAttention_M``, 1 head, size 128): the robot embedding as query,
  the human embeddings as keys and values, dot-product scores times HEIGHT's temperature
  (N_tokens / sqrt(128)), padding masked, softmax-weighted sum (B, 64);
- the node inputs of ``EndRNNLidar``: robot Linear 32, attended humans Linear 32, LiDAR
  Linear 64 (ReLU), concatenated (128); HEIGHT runs them through a GRU of 128 whose output
  the actor and critic MLPs (256-256 tanh, set by ``net_arch``) read. Here PPO is
  feed-forward: ``node_embedding`` (Linear 128, LayerNorm, tanh) stands in for the GRU and
  keeps its bounded (-1, 1) output without saturating. (Measured: with the bare ReLU
  features they grew to a mean |x| of 10 within 50k steps, driven by the value loss, and
  saturated 96 % of the actor's first tanh units; a Linear + tanh alone saturated 96 % of
  its own units by 50k steps.)

Inputs are first brought to order one by fixed factors (``INPUT_SCALE``): positions and
distances in units of 5 m, scan ranges in units of 10 m, velocities as they are.

Padding: a learned **null human** token is prepended to the human set and is always valid, so
no attention row is ever fully masked (torch's all-masked softmax is NaN): with 0 detections
the robot attends to the null token only. Padding rows are zeroed before embedding and masked
in both attentions, so their contents never reach the output.
"""
from __future__ import annotations

import math

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

OBS_KEYS = ("robot_node", "humans", "humans_mask", "obstacles")
# fixed input factors: robot node (v, omega, g_x, g_y, |g|), humans (p_x, p_y, v_x, v_y), obstacles
INPUT_SCALE = {"robot_node": (1.0, 1.0, 0.2, 0.2, 0.2), "humans": (0.2, 0.2, 1.0, 1.0), "obstacles": 0.1}


def lidar_cnn(n_rays: int, embed: int = 64) -> nn.Sequential:
    """HEIGHT's 1D CNN over (B, 1, n_rays) ranges -> (B, embed); the flattened size is found with
    one dummy forward."""
    conv = nn.Sequential(
        nn.Conv1d(1, 16, 10, stride=2), nn.ReLU(),
        nn.Conv1d(16, 32, 5, stride=2), nn.ReLU(),
        nn.Conv1d(32, 32, 5, stride=2), nn.ReLU(),
        nn.Conv1d(32, 32, 5, stride=2), nn.ReLU(),
        nn.Flatten(),
    )
    with torch.no_grad():
        n_flat = conv(torch.zeros(1, 1, n_rays)).shape[1]
    return nn.Sequential(conv, nn.Linear(n_flat, embed), nn.ReLU())


class HumanHumanSelfAttention(nn.Module):
    """HEIGHT's ``SpatialEdgeSelfAttn``: embed each human, multi-head self-attention over the valid
    ones (keys masked by ``valid``). (B, T, 4) -> (B, T, attn_size)."""

    def __init__(self, in_size: int = 4, attn_size: int = 128, heads: int = 8) -> None:
        super().__init__()
        self.embedding = nn.Sequential(nn.Linear(in_size, attn_size), nn.ReLU())
        self.q, self.k, self.v = (nn.Linear(attn_size, attn_size) for _ in range(3))
        self.attn = nn.MultiheadAttention(attn_size, heads, batch_first=True)

    def embed(self, humans: torch.Tensor) -> torch.Tensor:
        return self.embedding(humans)

    def forward(self, emb: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """``emb`` (B, T, attn_size) embedded tokens, ``valid`` (B, T) bool (at least one per row)."""
        out, _ = self.attn(self.q(emb), self.k(emb), self.v(emb), key_padding_mask=~valid, need_weights=False)
        return out


class RobotHumanAttention(nn.Module):
    """HEIGHT's ``EdgeAttention_M`` with one head: scores ``<W_r r, W_h h_i> * T / sqrt(d)``
    (T = number of tokens, HEIGHT's temperature), padding masked, softmax, weighted sum of h_i.
    (B, E) robot, (B, T, E) humans, (B, T) valid -> (B, E), (B, T) weights."""

    def __init__(self, embed: int = 64, attn_size: int = 128) -> None:
        super().__init__()
        self.robot_query = nn.Linear(embed, attn_size)
        self.human_key = nn.Linear(embed, attn_size)
        self.attn_size = attn_size

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, valid: torch.Tensor):
        scores = (self.human_key(humans) * self.robot_query(robot)[:, None, :]).sum(-1)
        scores = scores * (humans.shape[1] / math.sqrt(self.attn_size))
        weights = torch.softmax(scores.masked_fill(~valid, float("-inf")), dim=-1)
        return (weights[..., None] * humans).sum(1), weights


class HeightExtractor(BaseFeaturesExtractor):
    """HEIGHT's robot / human / obstacle branches for SB3 (see the module docstring).

    Input: the Dict of :func:`baselines.height.observation.height_observation_space`; output
    (B, 128) features in (-1, 1): the node embedding of robot 32 + attended humans 32 + LiDAR 64.
    """

    def __init__(self, observation_space: spaces.Dict, robot_embed: int = 64, human_embed: int = 64,
                 lidar_embed: int = 64, attn_size: int = 128, hh_heads: int = 8) -> None:
        missing = [k for k in OBS_KEYS if k not in getattr(observation_space, "spaces", {})]
        assert not missing, (f"HeightExtractor needs a Dict observation with keys {OBS_KEYS} (wrap the env in "
                             f"baselines.height.HeightObservation); missing {missing}")
        sp = observation_space.spaces
        assert sp["humans"].shape[-1] == 4 and sp["humans_mask"].shape == sp["humans"].shape[:1], (
            f"humans must be (N, 4) with a (N,) mask, got {sp['humans'].shape} and {sp['humans_mask'].shape}")
        super().__init__(observation_space, features_dim=robot_embed // 2 + human_embed // 2 + lidar_embed)
        self.robot_embed = nn.Sequential(nn.Linear(sp["robot_node"].shape[0], robot_embed), nn.ReLU())
        self.lidar_embed = lidar_cnn(sp["obstacles"].shape[0], lidar_embed)
        self.hh_attn = HumanHumanSelfAttention(4, attn_size, hh_heads)
        self.null_human = nn.Parameter(torch.zeros(1, 1, attn_size))
        self.spatial_linear = nn.Sequential(nn.Linear(attn_size, human_embed), nn.ReLU())
        self.rh_attn = RobotHumanAttention(human_embed, attn_size)
        assert robot_embed == human_embed, "HEIGHT's robot-human attention needs robot_embed == human_embed"
        self.node_inputs = nn.ModuleDict({
            "robot": nn.Sequential(nn.Linear(robot_embed, robot_embed // 2), nn.ReLU()),
            "humans": nn.Sequential(nn.Linear(human_embed, human_embed // 2), nn.ReLU()),
            "lidar": nn.Sequential(nn.Linear(lidar_embed, lidar_embed), nn.ReLU()),
        })
        n_node = robot_embed // 2 + human_embed // 2 + lidar_embed
        self.node_embedding = nn.Sequential(nn.Linear(n_node, n_node), nn.LayerNorm(n_node), nn.Tanh())
        for key in ("robot_node", "humans"):
            self.register_buffer(f"scale_{key}", torch.tensor(INPUT_SCALE[key]), persistent=False)
        self.last_rh_weights: torch.Tensor | None = None  # (B, 1 + N), null token first

    def human_tokens(self, humans: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Embedded human tokens with the null token first: (B, 1 + N, attn_size), valid (B, 1 + N)."""
        valid = mask > 0.5
        humans = torch.where(valid[..., None], humans, torch.zeros_like(humans))
        emb = self.hh_attn.embed(humans)
        null = self.null_human.expand(emb.shape[0], 1, -1)
        ones = torch.ones_like(valid[:, :1])
        return torch.cat([null, emb], 1), torch.cat([ones, valid], 1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        robot = self.robot_embed(observations["robot_node"] * self.scale_robot_node)
        lidar = self.lidar_embed(observations["obstacles"][:, None, :] * INPUT_SCALE["obstacles"])
        tokens, valid = self.human_tokens(observations["humans"] * self.scale_humans, observations["humans_mask"])
        humans = self.spatial_linear(self.hh_attn(tokens, valid))
        attended, weights = self.rh_attn(robot, humans, valid)
        self.last_rh_weights = weights.detach()
        n = self.node_inputs
        node = torch.cat([n["robot"](robot), n["humans"](attended), n["lidar"](lidar)], dim=-1)
        return self.node_embedding(node)
