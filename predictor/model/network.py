"""The stage 2 network: a Social-LSTM (Alahi et al. 2016) whose LSTM input also carries attention scores.

It sees and predicts displacements, not positions, so no scene's coordinate origin is learnt. A batch is whole
windows flattened into rows, pooled only within each window (:class:`PairIndex`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from attention_rl.features import Features

FUSIONS = ("embed", "weighted", "crowd", "none")
FRAMES = ("world", "local")
LOCAL_ONLY = ("cv_residual", "social_motion", "reflect_average")  # switches of the `improved` recipe's model


class PlainDict:
    """Plain-dict round trip of a settings dataclass (what checkpoints hold); an unknown field is refused."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Any:
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
        return cls(**d)

    def require_integers(self, prefix: str, minimum: int, *names: str) -> None:
        """Each named field an integer >= ``minimum`` (a bool is not one), else a ValueError naming it."""
        for name in names:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ValueError(f"{prefix}.{name} must be an integer >= {minimum}, got {value!r}")

    def require_non_negative(self, prefix: str, *names: str) -> None:
        """Each named field a number >= 0 (a bool is not one), else a ValueError naming ``prefix.name``."""
        for name in names:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{prefix}.{name} must be a number >= 0, got {value!r}")


@dataclass
class ModelConfig(PlainDict):
    """Paper's sizes as defaults; the schema of conf/predictor/social_lstm.yaml (pipelines.schema)."""

    fusion: str = "embed"  # embed | weighted | crowd (the scorer's crowd embedding, needs frame=local) | none
    embedding_dim: int = 64
    hidden_dim: int = 128
    grid_size: int = 4  # cells per side of the social grid
    neighborhood_size: float = 4.0  # side of the social grid in metres
    dropout: float = 0.1  # on each embedding's output
    log_sigma_min: float = -6.0  # clamp of log sigma (metres)
    log_sigma_max: float = 3.0
    rho_max: float = 1.0 - 1e-4  # keeps the covariance positive definite
    # the `improved` recipe (conf/recipe/improved.yaml); the defaults are the paper's model
    frame: str = "world"  # world | local: each pedestrian in its own frame
    cv_residual: bool = False  # the mean is a residual on constant velocity (zero-initialised: untrained = CV)
    reflect_average: bool = False  # average the scene with its mirror image: exact reflection equivariance
    still_speed: float = 0.0  # m/s; a pedestrian observed slower than this continues its last observed step
    modes: int = 0  # hypotheses of the multimodal head (predictor.model.modes; 0 = none)
    mode_steps: int = 12  # steps the head predicts
    mode_hidden: int = 128
    social_motion: bool = False  # neighbours also give their exact offset and relative displacement (frame=local)
    mode_scale: bool = False  # the head scales its residuals by a learned factor read from the observed speed
    crowd_dim: int = 50  # fusion=crowd: the width of the scorer's crowd embedding
    finetune_scorer: bool = False  # the model trains its own copy of the scorer (frame=local; not fusion=none)
    denoise_last: int = 0  # at prediction: hand-clicked scenes' last N observed positions on their line (0 = off)

    def __post_init__(self) -> None:
        if self.fusion not in FUSIONS:
            raise ValueError(f"predictor.fusion must be one of {FUSIONS}, got {self.fusion!r}")
        if self.frame not in FRAMES:
            raise ValueError(f"predictor.frame must be one of {FRAMES}, got {self.frame!r}")
        for name in ("cv_residual", "reflect_average", "mode_scale", "social_motion", "finetune_scorer"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"predictor.{name} must be true or false, got {getattr(self, name)!r}")
        self.require_non_negative("predictor", "still_speed")
        for name in LOCAL_ONLY:
            if getattr(self, name) and self.frame != "local":
                raise ValueError(f"predictor.{name}=true needs predictor.frame=local (the `improved` recipe)")
        if self.still_speed > 0 and not self.cv_residual:
            raise ValueError("predictor.still_speed > 0 needs predictor.cv_residual=true (a standing pedestrian "
                             "is predicted by constant velocity, i.e. still)")
        self.require_integers("predictor", 0, "modes", "denoise_last")
        if self.denoise_last == 1:
            raise ValueError("predictor.denoise_last must be 0 (off) or >= 2 (a line needs two points), got 1")
        self.require_integers("predictor", 1, "mode_steps", "mode_hidden", "crowd_dim")
        if self.modes == 1 or (self.modes and self.frame != "local"):
            raise ValueError(f"predictor.modes must be 0 or >= 2 and needs predictor.frame=local (the `improved` "
                             f"recipe), got modes={self.modes}, frame={self.frame!r}")
        if self.fusion == "crowd" and self.frame != "local":
            raise ValueError("predictor.fusion=crowd needs predictor.frame=local (the `improved` recipe's rollout "
                             "computes the crowd embedding at every step)")
        if self.fusion == "none":  # one recipe serves both fusions: the control has no scorer to tune
            self.finetune_scorer = False
        if self.finetune_scorer and self.frame != "local":
            raise ValueError(f"predictor.finetune_scorer=true needs predictor.frame=local (the `improved` recipe) "
                             f"and a fusion that reads the scorer, got frame={self.frame!r}, fusion={self.fusion!r}")
        for name in ("embedding_dim", "hidden_dim", "grid_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"predictor.{name} must be >= 1, got {getattr(self, name)}")
        if not self.neighborhood_size > 0:
            raise ValueError(f"predictor.neighborhood_size must be > 0, got {self.neighborhood_size}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"predictor.dropout must be in [0, 1), got {self.dropout}")
        if not self.log_sigma_min < self.log_sigma_max:
            raise ValueError(f"predictor.log_sigma_min {self.log_sigma_min} must be < log_sigma_max "
                             f"{self.log_sigma_max}")
        if not 0.0 < self.rho_max < 1.0:
            raise ValueError(f"predictor.rho_max must be in (0, 1), got {self.rho_max}")

    @property
    def uses_attention(self) -> bool:
        return self.fusion != "none"

    @property
    def stepwise_frames(self) -> bool:
        """The `improved` model, run by :func:`predictor.model.improved.local_rollout`."""
        return self.frame == "local"

    @property
    def cell_size(self) -> float:
        return self.neighborhood_size / self.grid_size


@dataclass
class PairIndex:
    """Ordered pairs (i, j), i != j, within each window of a batch (window, target, neighbour order), plus a
    (W, P_max) padded layout for the scorer; window w owns rows ``offsets[w]:offsets[w+1]``."""

    offsets: Tensor  # (W+1,) long
    i: Tensor  # (E,) long, target rows
    j: Tensor  # (E,) long, neighbour rows
    window: Tensor  # (N,) long, window of each row
    local: Tensor  # (N,) long, index of each row inside its window
    max_size: int  # P_max

    @property
    def n_windows(self) -> int:
        return int(self.offsets.numel() - 1)

    @property
    def n_peds(self) -> int:
        return int(self.offsets[-1])

    @property
    def n_pairs(self) -> int:
        return int(self.i.numel())

    @cached_property
    def slot(self) -> Tensor:
        """Row -> flat index into a (W * P_max) padded layout (cached: every rollout step reads it)."""
        return self.window * self.max_size + self.local

    @cached_property
    def pair_slot(self) -> Tensor:
        """Pair -> flat index into a (W, P_max, P_max) attention array."""
        return self.slot.index_select(0, self.i) * self.max_size + self.local.index_select(0, self.j)

    @classmethod
    def from_sizes(cls, sizes: Tensor | np.ndarray | list[int]) -> "PairIndex":
        sizes_t = torch.as_tensor(np.asarray(sizes), dtype=torch.long).reshape(-1)
        if sizes_t.numel() == 0:
            raise ValueError("PairIndex needs at least one window")
        if int(sizes_t.min()) < 1:
            raise ValueError(f"PairIndex: every window needs >= 1 pedestrian, sizes {sizes_t.tolist()}")
        offsets = torch.zeros(sizes_t.numel() + 1, dtype=torch.long)
        offsets[1:] = torch.cumsum(sizes_t, 0)
        W = sizes_t.numel()
        window = torch.repeat_interleave(torch.arange(W), sizes_t)
        local = torch.arange(int(offsets[-1])) - offsets[window]
        # all P_w^2 (i, j) of each window, then drop i == j
        sq = sizes_t * sizes_t
        pw = torch.repeat_interleave(torch.arange(W), sq)
        sq_off = torch.zeros(W + 1, dtype=torch.long)
        sq_off[1:] = torch.cumsum(sq, 0)
        q = torch.arange(int(sq_off[-1])) - sq_off[pw]
        size_p = sizes_t[pw]
        li, lj = q // size_p, q % size_p
        keep = li != lj
        base = offsets[pw][keep]
        return cls(offsets=offsets, i=base + li[keep], j=base + lj[keep], window=window, local=local,
                   max_size=int(sizes_t.max()))

    def tiled(self, k: int) -> "PairIndex":
        """k copies of every window, copy-major (k samples, or a scene and its mirror image, in one batch)."""
        sizes = (self.offsets[1:] - self.offsets[:-1]).repeat(k).cpu()
        return PairIndex.from_sizes(sizes).to(self.offsets.device)

    def to(self, device: torch.device | str) -> "PairIndex":
        return dataclasses.replace(self, offsets=self.offsets.to(device), i=self.i.to(device),
                                   j=self.j.to(device), window=self.window.to(device),
                                   local=self.local.to(device))


def pair_offsets(positions: Tensor, pairs: PairIndex) -> Tensor:
    """Each pair's offset x_j - x_i (..., E, 2) from positions (..., N, 2)."""
    return positions.index_select(-2, pairs.j) - positions.index_select(-2, pairs.i)


def grid_cells(positions: Tensor, pairs: PairIndex, config: ModelConfig) -> tuple[Tensor, Tensor]:
    """Whether each pair's neighbour is in its target's grid, and its flat index i * G^2 + iy * G + ix."""
    return grid_cells_from_offsets(pair_offsets(positions, pairs), pairs, config)


def grid_cells_from_offsets(d: Tensor, pairs: PairIndex, config: ModelConfig) -> tuple[Tensor, Tensor]:
    """:func:`grid_cells` from the offsets x_j - x_i (..., E, 2), in whatever frame the grid is laid out."""
    G = config.grid_size
    cell = torch.floor(d / config.cell_size + G / 2)
    inside = ((cell >= 0) & (cell < G)).all(dim=-1)
    cell = cell.clamp(0, G - 1).long()
    return inside, pairs.i * (G * G) + cell[..., 1] * G + cell[..., 0]


def pool(values: Tensor, index: Tensor, n_peds: int, config: ModelConfig) -> Tensor:
    """Sum per-pair values (M, D) into their (target, cell): (N, G^2 * D), cell-major (Social-LSTM's tensor)."""
    G2 = config.grid_size**2
    out = values.new_zeros(n_peds * G2, values.shape[-1])
    out.index_add_(0, index, values)
    return out.view(n_peds, G2 * values.shape[-1])


@dataclass
class Gaussian2D:
    """Per-row bivariate Gaussian over the next displacement."""

    mu: Tensor  # (..., 2)
    log_sigma: Tensor  # (..., 2), clamped
    rho: Tensor  # (...,), |rho| <= rho_max

    @property
    def sigma(self) -> Tensor:
        return torch.exp(self.log_sigma)

    def nll(self, target: Tensor) -> Tensor:
        """Negative log-likelihood of target (..., 2), elementwise (...)."""
        sigma = self.sigma
        z = (target - self.mu) / sigma
        one_m_r2 = 1.0 - self.rho * self.rho
        q = (z[..., 0] ** 2 + z[..., 1] ** 2 - 2.0 * self.rho * z[..., 0] * z[..., 1]) / one_m_r2
        return math.log(2.0 * math.pi) + self.log_sigma.sum(-1) + 0.5 * torch.log(one_m_r2) + 0.5 * q

    def sample(self, generator: torch.Generator | None = None) -> Tensor:
        e = torch.randn(self.mu.shape, generator=generator, dtype=self.mu.dtype, device=self.mu.device)
        s = self.sigma
        x = self.mu[..., 0] + s[..., 0] * e[..., 0]
        y = self.mu[..., 1] + s[..., 1] * (self.rho * e[..., 0] + torch.sqrt(1.0 - self.rho**2) * e[..., 1])
        return torch.stack((x, y), dim=-1)

    def __getitem__(self, index: Any) -> "Gaussian2D":
        return Gaussian2D(self.mu[index], self.log_sigma[index], self.rho[index])


def gaussian_from_raw(raw: Tensor, config: ModelConfig) -> Gaussian2D:
    """Output layer (..., 5) -> valid Gaussian: sigma = exp(clamped log sigma), rho = tanh, clamped."""
    log_sigma = raw[..., 2:4].clamp(config.log_sigma_min, config.log_sigma_max)
    rho = torch.tanh(raw[..., 4]).clamp(-config.rho_max, config.rho_max)
    return Gaussian2D(raw[..., 0:2], log_sigma, rho)


class ModeHead(nn.Module):
    """The multimodal head: per hypothesis a residual and a spread per step and a logit (``scale``: one factor)."""

    def __init__(self, hidden_dim: int, k: int, pred_len: int, width: int, scale: bool = False) -> None:
        super().__init__()
        self.k, self.pred_len, self.scale = k, pred_len, scale
        self.layers = nn.Sequential(nn.Linear(hidden_dim + 2 + 2 * scale, width), nn.ReLU(), nn.Linear(width, width),
                                    nn.ReLU(), nn.Linear(width, k * (3 * pred_len + 1) + scale))

    def forward(self, x: Tensor) -> Tensor:
        return self.layers(x)


class SocialLSTM(nn.Module):
    """Social-LSTM with attention fusion (``embed``: a_ij pooled in the grid as a third input; ``weighted``: a_ij
    scales neighbour j's hidden state; ``crowd``: the scorer's crowd embedding); one :meth:`step` per frame."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or ModelConfig()
        E, H, G2 = config.embedding_dim, config.hidden_dim, config.grid_size**2
        self.position_embedding = nn.Linear(2, E)  # (dx, dy)
        self.hidden_embedding = nn.Linear(H, E)
        self.social_embedding = nn.Linear(G2 * E, E)
        n_parts = 2
        if config.fusion == "embed":
            self.attention_input = nn.Linear(1, E)
            self.attention_embedding = nn.Linear(G2 * E, E)
            n_parts = 3
        if config.fusion == "crowd":
            self.crowd_embedding = nn.Linear(config.crowd_dim, E)
            n_parts = 3
        if config.social_motion:  # (offset x, y, relative displacement x, y) of each neighbour, pooled
            self.motion_input = nn.Linear(4, E)
            self.motion_embedding = nn.Linear(G2 * E, E)
            n_parts += 1
        self.dropout = nn.Dropout(config.dropout)
        self.cell = nn.LSTMCell(n_parts * E, H)
        self.output = nn.Linear(H, 5)
        if config.cv_residual:  # zero mean rows: an untrained model predicts exactly constant velocity
            with torch.no_grad():
                self.output.weight[0:2].zero_()
                self.output.bias[0:2].zero_()
        self.modes = (ModeHead(H, config.modes, config.mode_steps, config.mode_hidden, config.mode_scale)
                      if config.modes else None)
        self.scorer_net: nn.Module | None = None  # finetune_scorer: the scorer this model trains (attach_scorer)

    def attach_scorer(self, scorer_net: nn.Module) -> None:
        """Own ``scorer_net`` and train it with the rest (its weights join the state dict)."""
        if not self.config.finetune_scorer:
            raise ValueError("attach_scorer needs predictor.finetune_scorer=true")
        if self.config.fusion == "crowd" and int(scorer_net.output_dim) != self.config.crowd_dim:
            raise ValueError(f"predictor.crowd_dim={self.config.crowd_dim} but the scorer's crowd embedding has "
                             f"{scorer_net.output_dim} values")
        for p in scorer_net.parameters():
            p.requires_grad_(True)
        self.scorer_net = scorer_net.to(self.output.weight.device).train(self.training)

    def attach_modes(self, k: int, pred_len: int, width: int, scale: bool = False) -> None:
        """A fresh K-hypothesis head, recorded in the config so that a checkpoint rebuilds it."""
        self.config = dataclasses.replace(self.config, modes=k, mode_steps=pred_len, mode_hidden=width,
                                          mode_scale=scale)
        device = self.output.weight.device
        self.modes = ModeHead(self.config.hidden_dim, k, pred_len, width, scale).to(device)

    @property
    def input_dim(self) -> int:
        return self.cell.input_size

    def init_state(self, n: int, device: torch.device | str | None = None) -> tuple[Tensor, Tensor]:
        H = self.config.hidden_dim
        dev = device if device is not None else self.output.weight.device
        return torch.zeros(n, H, device=dev), torch.zeros(n, H, device=dev)

    def step(
        self,
        displacement: Tensor,
        offsets: Tensor,
        state: tuple[Tensor, Tensor],
        pairs: PairIndex,
        attention: Tensor | None = None,
        motion: Tensor | None = None,
        grid_snap: float | None = None,
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        """One frame: displacement (N, 2), pair offsets (E, 2) in the grid's frame, weights a_ij (E,) (or crowd
        embeddings), motion (E, 4). ``grid_snap`` rounds offsets so a neighbour on a cell border keeps its cell."""
        cfg = self.config
        h, c = state
        N = displacement.shape[0]
        if cfg.uses_attention and attention is None:
            raise ValueError(f"predictor.fusion={cfg.fusion!r} needs attention weights")
        if cfg.social_motion and motion is None:
            raise ValueError("predictor.social_motion=true needs each pair's motion (offset, relative displacement)")
        with torch.no_grad():  # cell indices are integers: no gradient
            grid = offsets.detach() if grid_snap is None else torch.round(offsets.detach() / grid_snap) * grid_snap
            inside, index = grid_cells_from_offsets(grid, pairs, cfg)
        sel = torch.nonzero(inside).squeeze(-1)
        # index_select, not t[sel]: the same gather, several times faster on these 1-D row indices
        idx = index.index_select(0, sel)
        neigh = pairs.j.index_select(0, sel)

        parts = [self.dropout(torch.relu(self.position_embedding(displacement)))]
        e_h = torch.relu(self.hidden_embedding(h))
        vals = e_h.index_select(0, neigh)
        if cfg.fusion == "weighted":
            vals = vals * attention.index_select(0, sel).unsqueeze(-1)  # type: ignore[union-attr]
        social = pool(vals, idx, N, cfg)
        parts.append(self.dropout(torch.relu(self.social_embedding(social))))
        if cfg.fusion == "embed":
            a = torch.relu(self.attention_input(attention.index_select(0, sel).unsqueeze(-1)))  # type: ignore[union-attr]
            parts.append(self.dropout(torch.relu(self.attention_embedding(pool(a, idx, N, cfg)))))
        if cfg.fusion == "crowd":
            if attention.shape != (N, cfg.crowd_dim):  # type: ignore[union-attr]
                raise ValueError(f"predictor.fusion=crowd needs a crowd embedding of shape {(N, cfg.crowd_dim)}, "
                                 f"got {tuple(attention.shape)}")  # type: ignore[union-attr]
            parts.append(self.dropout(torch.relu(self.crowd_embedding(attention))))
        if cfg.social_motion:
            m = torch.relu(self.motion_input(motion.index_select(0, sel)))  # type: ignore[union-attr]
            parts.append(self.dropout(torch.relu(self.motion_embedding(pool(m, idx, N, cfg)))))
        h, c = self.cell(torch.cat(parts, dim=-1), (h, c))
        return self.output(h), (h, c)

    def forward(self, positions: Tensor, pairs: PairIndex, attention: Tensor | None = None) -> Tensor:
        """Teacher forcing over positions (N, T, 2): raw outputs (N, T-1, 5) for the displacements into 1..T-1."""
        if self.config.stepwise_frames:
            raise ValueError("a predictor.frame=local model runs through predictor.model.improved.local_rollout")
        N, T, _ = positions.shape
        if T < 2:
            raise ValueError(f"forward needs >= 2 frames, got positions of shape {tuple(positions.shape)}")
        if self.config.uses_attention:
            if attention is None:
                raise ValueError(f"predictor.fusion={self.config.fusion!r} needs attention weights")
            if attention.shape[0] < T - 1 or attention.shape[1] != pairs.n_pairs:
                raise ValueError(f"attention shape {tuple(attention.shape)} != ({T - 1}, {pairs.n_pairs})")
        disp = torch.zeros_like(positions)
        disp[:, 1:] = positions[:, 1:] - positions[:, :-1]
        offsets = pair_offsets(positions.transpose(0, 1)[: T - 1], pairs)  # (T-1, E, 2): all steps at once
        state = self.init_state(N, positions.device)
        outs = []
        for t in range(T - 1):
            att = attention[t] if attention is not None and self.config.uses_attention else None
            out, state = self.step(disp[:, t], offsets[t], state, pairs, att)
            outs.append(out)
        return torch.stack(outs, dim=1)

    def gaussian(self, raw: Tensor) -> Gaussian2D:
        return gaussian_from_raw(raw, self.config)


@dataclass
class RolloutResult:
    """What a rollout returns (either recipe): predicted positions and what was fed on the way."""

    predictions: Tensor  # (N, pred_len, 2) positions of frames obs_len..obs_len+pred_len-1
    inputs: Tensor  # (N, obs_len + pred_len - 1, 2) positions fed at each step (observed, then predicted)
    attention: Tensor | None  # (obs_len + pred_len - 1, E) weights used at each step
    velocities: Tensor | None  # (W, steps, P_max, 2) scorer-input velocities of each step's frame
    headings: Tensor | None  # (W, steps, P_max)
    features: list[Features] = field(default_factory=list)  # per step, if inspect=True
    gaussians: Gaussian2D | None = None  # (N, pred_len) world Gaussian of each step's displacement
    covariances: Tensor | None = None  # (N, pred_len, 2, 2) their covariances
    encoding: Any = None  # predictor.model.modes.Encoding after the observed frames
    mean_displacements: Tensor | None = None  # (N, pred_len, 2) each step's mean displacement (world)
