"""ITRA / Control-ITRA: one step of a per-agent VRNN on an ego-centric birdview.

    e_t   = Enc(b_t; FiLM(ts, h_{t-1}))                 CNN, stride-4 first conv
    z_t   ~ N(0, I) (prior; the runtime draws it)  or  q(z | a*_t, e_t, h_{t-1}) (training)
    a_t   = Dec(e_t, z_t, h_{t-1}, v_t; FiLM(ts, h_{t-1}))  -> (acceleration, steering), bounded
    h_t   = GRU(h_{t-1}, [e_t, z_t, a_t, v_t])

FiLM (Perez et al. 2018) on the input of every intermediate layer of the
encoder (conv2, conv3, fc) and of the decoder (fc2, out): x~ = gamma x + beta with
gamma = 1 + m * dgamma(ts, h), beta = m * beta(ts, h), m the target-speed mask,
so an agent without a target speed (m = 0) gets exactly gamma = 1, beta = 0.

`StepModel` (in this file) is what is exported: the contract of src/model/spec.rs.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F


@dataclass
class ModelConfig:
    in_channels: int = 9
    # birdview planes after the nine standard ones (names the renderer knows,
    # e.g. "lane_centres"); in_channels counts them
    extra_channels: tuple = ()
    conv_channels: tuple = (16, 32, 32)
    embed: int = 128
    recurrent: int = 128
    latent: int = 4
    dec_hidden: int = 128
    film_hidden: int = 64
    post_hidden: int = 64
    # kinematic limits the action head is bounded by (written to the metadata)
    max_acceleration: float = 4.0
    max_deceleration: float = 8.0
    max_steering: float = 0.5
    max_speed: float = 40.0
    speed_scale: float = 10.0   # v / speed_scale as network input

    def to_dict(self):
        d = asdict(self)
        d["conv_channels"] = list(self.conv_channels)
        d["extra_channels"] = list(self.extra_channels)
        return d

    @staticmethod
    def from_dict(d):
        d = dict(d)
        d["conv_channels"] = tuple(d["conv_channels"])
        d["extra_channels"] = tuple(d.get("extra_channels", ()))
        return ModelConfig(**d)

    def channels(self, standard) -> list:
        """The birdview's planes in order: the standard ones, then the extras."""
        return list(standard) + list(self.extra_channels)


class FiLMGen(nn.Module):
    """gamma, beta for every FiLM'd layer from (target speed, h_{t-1}), masked."""

    def __init__(self, cfg: ModelConfig, sizes):
        super().__init__()
        self.sizes = list(sizes)
        self.fc1 = nn.Linear(1 + cfg.recurrent, cfg.film_hidden)
        self.fc2 = nn.Linear(cfg.film_hidden, 2 * sum(self.sizes))
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)
        self.speed_scale = cfg.speed_scale

    def forward(self, ts, mask, h):
        x = torch.cat([ts / self.speed_scale, h], 1)
        p = self.fc2(F.relu(self.fc1(x))) * mask          # [N, 2 * sum]
        out, o = [], 0
        for s in self.sizes:
            dg, b = p[:, o:o + s], p[:, o + s:o + 2 * s]
            out.append((1.0 + dg, b))
            o += 2 * s
        return out


def film(x, gb):
    g, b = gb
    if x.dim() == 4:
        g, b = g[:, :, None, None], b[:, :, None, None]
    return g * x + b


class Core(nn.Module):
    fast_conv1 = True   # conv1 on channels-last input in training (conv1_apply); False only to benchmark NCHW

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        c1, c2, c3 = cfg.conv_channels
        self.conv1 = nn.Conv2d(cfg.in_channels, c1, 4, stride=4)          # 64 -> 16
        self.conv2 = nn.Conv2d(c1, c2, 3, stride=2, padding=1)             # 16 -> 8
        self.conv3 = nn.Conv2d(c2, c3, 3, stride=2, padding=1)             # 8 -> 4
        self.enc_fc = nn.Linear(c3 * 16, cfg.embed)
        Z, R, E = cfg.latent, cfg.recurrent, cfg.embed
        self.dec_fc1 = nn.Linear(E + Z + R + 1, cfg.dec_hidden)
        self.dec_fc2 = nn.Linear(cfg.dec_hidden, cfg.dec_hidden)
        self.dec_out = nn.Linear(cfg.dec_hidden, 2)
        nn.init.uniform_(self.dec_out.weight, -1e-3, 1e-3)
        nn.init.zeros_(self.dec_out.bias)
        self.gru = nn.GRUCell(E + Z + 2 + 1, R)
        # FiLM on the inputs of conv2, conv3, enc_fc (channel-wise), dec_fc2, dec_out
        self.film = FiLMGen(cfg, [c1, c2, c3, cfg.dec_hidden, cfg.dec_hidden])
        # posterior q(z | a*, future hint, e, h) (training only; not exported)
        self.post_fc1 = nn.Linear(E + 2 + 8 + R, cfg.post_hidden)
        self.post_fc2 = nn.Linear(cfg.post_hidden, 2 * Z)

    # -- pieces -----------------------------------------------------------------
    def films(self, ts, mask, h):
        return self.film(ts, mask, h)

    def conv1_apply(self, bv):
        """conv1 on a channels-last copy of the birdview: the same function as
        self.conv1 (tested in test_train_model.py), but oneDNN's NHWC kernels
        make its weight gradient ~2x cheaper than NCHW on CPU (measured in
        MODEL_CARD.md, "Throughput"). The ONNX export keeps the plain NCHW
        Conv node: the runtime graph does not change."""
        if not self.fast_conv1 or torch.onnx.is_in_onnx_export():
            return self.conv1(bv)
        return self.conv1(bv.contiguous(memory_format=torch.channels_last))

    def encode(self, bv, fl):
        x = F.relu(self.conv1_apply(bv))
        x = F.relu(self.conv2(film(x, fl[0])))
        x = F.relu(self.conv3(film(x, fl[1])))
        x = film(x, fl[2]).flatten(1)
        return F.relu(self.enc_fc(x))

    def decode(self, e, z, h, v, fl):
        x = F.relu(self.dec_fc1(torch.cat([e, z, h, v], 1)))
        x = F.relu(self.dec_fc2(film(x, fl[3])))
        u = self.dec_out(film(x, fl[4]))
        return self.bound(u)

    def bound(self, u):
        cfg = self.cfg
        t = torch.tanh(u)
        acc = cfg.max_acceleration * F.relu(t[:, :1]) - cfg.max_deceleration * F.relu(-t[:, :1])
        steer = cfg.max_steering * t[:, 1:]
        return torch.cat([acc, steer], 1)

    def norm_action(self, a):
        cfg = self.cfg
        acc = torch.where(a[:, :1] >= 0, a[:, :1] / cfg.max_acceleration, a[:, :1] / cfg.max_deceleration)
        return torch.cat([acc, a[:, 1:] / cfg.max_steering], 1)

    def posterior(self, a_star, hint, e, h):
        x = F.relu(self.post_fc1(torch.cat([self.norm_action(a_star), hint, e, h], 1)))
        mu, logstd = self.post_fc2(x).chunk(2, 1)
        return mu, torch.clamp(logstd, -6.0, 2.0)

    def recur(self, h, e, z, a, v):
        return self.gru(torch.cat([e, z, self.norm_action(a), v], 1), h)

    # -- one step ---------------------------------------------------------------
    def step(self, bv, h, speed, ts, mask, z=None, a_star=None, noise=None, hint=None, prior_rows=None):
        """Returns action, next h, and (mu, logstd) of q when a_star is given.
        Without a_star, z is the given prior sample."""
        v = speed / self.cfg.speed_scale
        fl = self.films(ts, mask, h)
        e = self.encode(bv, fl)
        q = None
        if a_star is not None:
            if hint is None:
                hint = torch.zeros(a_star.shape[0], 8, device=a_star.device)
            mu, logstd = self.posterior(a_star, hint, e, h)
            if prior_rows is not None:
                keep = (~prior_rows).float()[:, None]
                mu, logstd = mu * keep, logstd * keep
            if noise is None:
                noise = torch.randn_like(mu)
            z = mu + torch.exp(logstd) * noise
            q = (mu, logstd)
        a = self.decode(e, z, h, v, fl)
        h1 = self.recur(h, e, z, a, v)
        return a, h1, q


class StepModel(nn.Module):
    """The exported graph: the contract's inputs and outputs, prior sampling."""

    def __init__(self, core: Core):
        super().__init__()
        self.core = core

    def forward(self, birdview, recurrent_state, latent_noise, speed, target_speed, target_speed_mask):
        a, h1, _ = self.core.step(birdview, recurrent_state, speed, target_speed, target_speed_mask, z=latent_noise)
        return a, h1


def count_params(m: nn.Module, exported_only=True):
    n = 0
    for name, p in m.named_parameters():
        if exported_only and "post_" in name:
            continue
        n += p.numel()
    return n


def macs_per_agent(cfg: ModelConfig) -> dict:
    c1, c2, c3 = cfg.conv_channels
    E, Z, R, D = cfg.embed, cfg.latent, cfg.recurrent, cfg.dec_hidden
    m = {
        "conv1": 16 * 16 * c1 * cfg.in_channels * 16,
        "conv2": 8 * 8 * c2 * c1 * 9,
        "conv3": 4 * 4 * c3 * c2 * 9,
        "enc_fc": c3 * 16 * E,
        "film": (1 + R) * cfg.film_hidden + cfg.film_hidden * 2 * (c1 + c2 + c3 + 2 * D),
        "decoder": (E + Z + R + 1) * D + D * D + D * 2,
        "gru": 3 * (E + Z + 3) * R + 3 * R * R,
    }
    m["total"] = sum(m.values())
    return m
