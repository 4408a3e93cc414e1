"""Pieces NAR and NIAR share: input scales, agent frames, the 2-D Gaussian head, checkpoints.

Actions are displacements over one 0.4 s step in the agent's frame (m); a state is a position.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import torch
from torch import nn

from planner import atomic

POS_SCALE = 0.25  # positions and goals enter the networks in units of 4 m
STEP_SCALE = 2.0  # per-step displacements (~0.5 m) enter in units of 0.5 m
MIN_STD_M = 0.01  # the data has 1 cm resolution: narrower Gaussians would only fit rounding
LOG_2PI = math.log(2.0 * math.pi)
_MIN_HEADING_STEP_M = 1e-3  # as in planner.models.data: standing still gives no heading


def headings(hist_xy: torch.Tensor, hist_valid: torch.Tensor) -> torch.Tensor:
    """(A,) heading (rad) of each history at its last sample: the direction from the latest earlier
    sample that is far enough back to show motion (as `data.heading_at`); 0 for a standing person.

    hist_xy (A, O, 2) world, hist_valid (A, O) bool, the last sample valid.
    """
    o = hist_xy.shape[1]
    d = hist_xy[:, -1:, :] - hist_xy[:, :-1, :]  # (A, O-1, 2)
    # contiguous validity back from now (a gap ends the usable history)
    contiguous = torch.flip(torch.cumprod(torch.flip(hist_valid[:, :-1].to(torch.int32), [1]), 1), [1]).bool()
    lag = torch.arange(o - 1, 0, -1, dtype=hist_xy.dtype)  # steps back from now
    moved = d.norm(dim=-1) > _MIN_HEADING_STEP_M * lag
    ok = contiguous & moved
    # the latest ok sample: the largest index with ok
    idx = torch.where(ok, torch.arange(o - 1).expand_as(ok), torch.full_like(ok, -1, dtype=torch.long)).max(1).values
    pick = d[torch.arange(len(idx)), idx.clamp(min=0)]
    yaw = torch.atan2(pick[:, 1], pick[:, 0])
    return torch.where(idx >= 0, yaw, torch.zeros_like(yaw))


def rotations(yaw: torch.Tensor) -> torch.Tensor:
    """(..., 2, 2): world vectors into the frame whose x axis points along `yaw` (rad)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([torch.stack([c, s], -1), torch.stack([-s, c], -1)], -2)


def history_features(
    hist: torch.Tensor, valid: torch.Tensor, velocity_step: torch.Tensor | None = None
) -> torch.Tensor:
    """(N, O, 5) encoder tokens: scaled position, scaled displacement from the previous sample, valid flag.

    hist (N, O, 2) in the agent's frame, zero where invalid; valid (N, O) bool. With velocity_step
    (N, 2), the tracked velocity times the model step (m), the tokens are (N, O, 7): that step,
    scaled, on the newest token and zero on the others.
    """
    prev_ok = torch.cat([torch.zeros_like(valid[:, :1]), valid[:, :-1]], 1) & valid
    step = torch.cat([torch.zeros_like(hist[:, :1]), hist[:, 1:] - hist[:, :-1]], 1)
    step = torch.where(prev_ok[..., None], step, torch.zeros_like(step))
    parts = [hist * POS_SCALE, step * STEP_SCALE, valid[..., None].to(hist.dtype)]
    if velocity_step is not None:
        now = torch.zeros_like(hist)
        now[:, -1] = velocity_step * STEP_SCALE
        parts.append(now)
    return torch.cat(parts, -1)


def last_step(hist: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(N, 2) the displacement over the last observed step (0 if the sample before is missing)."""
    d = hist[:, -1] - hist[:, -2]
    return torch.where((valid[:, -1] & valid[:, -2])[:, None], d, torch.zeros_like(d))


def cholesky(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Lower-triangular factor L = [[l11, 0], [l21, l22]] of a 2x2 covariance from (..., 3) raw outputs.

    Diagonals are softplus + MIN_STD_M, so Sigma = L L^T is positive definite by construction.
    Returned in metres per step.
    """
    l11 = nn.functional.softplus(raw[..., 0]) / STEP_SCALE + MIN_STD_M
    l22 = nn.functional.softplus(raw[..., 1]) / STEP_SCALE + MIN_STD_M
    l21 = raw[..., 2] / STEP_SCALE
    return l11, l21, l22


def whiten(err: torch.Tensor, l11: torch.Tensor, l21: torch.Tensor, l22: torch.Tensor) -> torch.Tensor:
    """L^{-1} err for (..., 2) errors (forward substitution)."""
    z1 = err[..., 0] / l11
    z2 = (err[..., 1] - l21 * z1) / l22
    return torch.stack([z1, z2], -1)


def colour(z: torch.Tensor, l11: torch.Tensor, l21: torch.Tensor, l22: torch.Tensor) -> torch.Tensor:
    """L z for (..., 2) standard-normal draws."""
    return torch.stack([l11 * z[..., 0], l21 * z[..., 0] + l22 * z[..., 1]], -1)


def gaussian_log_prob(
    a: torch.Tensor, mu: torch.Tensor, l11: torch.Tensor, l21: torch.Tensor, l22: torch.Tensor
) -> torch.Tensor:
    """log N(a; mu, L L^T) for (..., 2) actions; (...,) nats."""
    z = whiten(a - mu, l11, l21, l22)
    return -0.5 * (z * z).sum(-1) - torch.log(l11) - torch.log(l22) - LOG_2PI


def standard_log_prob(z: torch.Tensor) -> torch.Tensor:
    """log N(z; 0, I) for (..., 2); (...,) nats."""
    return -0.5 * (z * z).sum(-1) - LOG_2PI


def masked_max(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Max over dim -2 of (..., M, F) where mask (..., M) is True; 0 where no entry is."""
    # masked_fill + amax: the same values as where + max, and cheaper
    # (amax splits the gradient between exact ties, where max picks one)
    out = x.masked_fill(~mask[..., None], torch.finfo(x.dtype).min).amax(-2)
    return out.masked_fill(~mask.any(-1, keepdim=True), 0.0)


def transformer(d_model: int, heads: int, layers: int) -> nn.TransformerEncoder:
    """The transformer stack both models use (pre-norm, feed-forward 2 d, no dropout, batch first);
    with a causal mask it is NIAR's decoder."""
    layer = nn.TransformerEncoderLayer(
        d_model, heads, dim_feedforward=2 * d_model, dropout=0.0, batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


def run_transformer(
    stack: nn.TransformerEncoder,
    x: torch.Tensor,
    padding: torch.Tensor | None = None,
    causal: torch.Tensor | None = None,
) -> torch.Tensor:
    """`stack(x, mask=causal, src_key_padding_mask=padding)` for a `transformer` stack; x (N, L, d),
    padding (N, L) bool (True: a padded step), causal (L, L) additive float mask (-inf above the
    diagonal) or None.

    In inference (eval mode, no gradients) each layer's fused kernel is called directly with the
    masks the module would give it: the same kernel and the same numbers (tested bit for bit),
    without the module's per-call eligibility checks, which cost as much as the kernel for the
    planner's small batches (6 agents x 8 steps; benchmarks/learned_planners.py times it).
    Training, gradient-enabled calls,
    autocast, torch's fast path switched off, a stack with a final norm and layers the fused kernel
    does not cover go through the module. Forward hooks on the layers are not run on the fused path
    (checking for them costs what this saves; the models register none).
    """
    if (
        stack.training
        or torch.is_grad_enabled()
        or torch.is_autocast_enabled()
        or stack.norm is not None
        or not torch.backends.mha.get_fastpath_enabled()
        or not all(_fused_ok(layer) for layer in stack.layers)
    ):
        return stack(x, mask=causal, src_key_padding_mask=padding, is_causal=causal is not None)
    pad = None
    if padding is not None:  # as the module's canonical mask: 0 where kept, -inf where padded
        pad = torch.zeros(padding.shape, dtype=x.dtype, device=x.device).masked_fill_(padding, float("-inf"))
    for layer in stack.layers:
        attn = layer.self_attn
        mask, mask_type = attn.merge_masks(causal, pad, x)
        x = torch._transformer_encoder_layer_fwd(
            x,
            attn.embed_dim,
            attn.num_heads,
            attn.in_proj_weight,
            attn.in_proj_bias,
            attn.out_proj.weight,
            attn.out_proj.bias,
            layer.activation_relu_or_gelu == 2,
            layer.norm_first,
            layer.norm1.eps,
            layer.norm1.weight,
            layer.norm1.bias,
            layer.norm2.weight,
            layer.norm2.bias,
            layer.linear1.weight,
            layer.linear1.bias,
            layer.linear2.weight,
            layer.linear2.bias,
            mask,
            mask_type,
        )
    return x


def _fused_ok(layer: nn.TransformerEncoderLayer) -> bool:
    """The layer conditions of `nn.TransformerEncoderLayer`'s fused path (those a model can change)."""
    attn = layer.self_attn
    return bool(
        attn.batch_first
        and attn.in_proj_bias is not None
        and attn._qkv_same_embed_dim
        and layer.activation_relu_or_gelu
        and layer.norm1.eps == layer.norm2.eps
        and attn.num_heads % 2 == 0
    )


def encode_history(
    token: nn.Linear,
    pos: torch.Tensor,
    encoder: nn.TransformerEncoder,
    hist: torch.Tensor,
    valid: torch.Tensor,
    velocity_step: torch.Tensor | None = None,
) -> torch.Tensor:
    """(N, d) the encoder's output at the current step (always valid) for histories (N, O, 2) in each
    agent's frame: tokens of `history_features` (with `velocity_step` where given) plus the positional
    embedding `pos` (O, d), padded steps masked."""
    x = token(history_features(hist, valid, velocity_step)) + pos
    return run_transformer(encoder, x, padding=~valid)[:, -1]


# ---- checkpoints ----


def save_model(model: nn.Module, path: Path, kind: str, version: int, meta: dict[str, Any] | None = None) -> None:
    """Write weights with their kind, version and config, so loading can check them (atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "kind": kind,
        "version": version,
        "config": dataclasses.asdict(model.config),
        "state_dict": model.state_dict(),
        "meta": dict(meta or {}),
    }
    atomic_save(payload, path)


def atomic_save(obj: Any, path: Path) -> None:
    """torch.save to `path` through `planner.atomic.writing`: `path` is whole or absent, never half."""
    with atomic.writing(Path(path)) as f:
        torch.save(obj, f)


def read_torch_file(path: Path, what: str = "planner.models checkpoint") -> Any:
    """torch.load(path) on the CPU with weights_only=True; a file torch cannot read (not a torch file,
    corrupt, truncated, empty, a directory) raises ValueError naming `path` and `what` was expected."""
    path = Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    # any error: torch.load has no single one for a bad file (UnpicklingError for junk or another
    # format, EOFError when empty, RuntimeError or OSError when truncated, struct.error, ...)
    except Exception as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else type(e).__name__
        raise ValueError(f"{path}: not a readable {what} (not a torch file, or corrupt or truncated: {reason})") from e


def load_payload(path: Path, kind: str, version: int) -> dict[str, Any]:
    """Read a checkpoint written by `save_model` and check it is a `kind` model of `version`.

    FileNotFoundError if `path` is not a file; ValueError naming `path` for anything else wrong with it
    (unreadable, another kind or version, missing entries)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such weights file (train one with `twin train {kind} --out {path}`)")
    payload = read_torch_file(path)
    if not isinstance(payload, dict) or "kind" not in payload:
        raise ValueError(f"{path}: not a planner.models checkpoint")
    if payload["kind"] != kind:
        raise ValueError(f"{path}: holds a {payload['kind']!r} model, expected {kind!r}")
    if payload.get("version") != version:
        raise ValueError(
            f"{path}: {kind} weights of format version {payload.get('version')}, this code reads "
            f"version {version}; retrain with `twin train {kind} --out {path}`"
        )
    missing = [k for k in ("config", "state_dict", "meta") if not isinstance(payload.get(k), dict)]
    if missing:
        raise ValueError(f"{path}: not a whole {kind} checkpoint (no {', '.join(missing)})")
    return payload


def model_config(config_cls: type, payload: dict[str, Any], path: Path) -> Any:
    """`config_cls(**payload["config"])`, or ValueError naming `path` if the stored config does not fit."""
    try:
        return config_cls(**payload["config"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: its config does not fit {config_cls.__name__}: {e}") from e


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (resolved; either may not exist yet)."""
    return Path(a).resolve() == Path(b).resolve()


def load_state(model: nn.Module, payload: dict[str, Any], path: Path) -> None:
    """Load the state dict, naming any parameter whose shape does not match."""
    own = model.state_dict()
    theirs = payload["state_dict"]
    if not all(isinstance(v, torch.Tensor) for v in theirs.values()):
        raise ValueError(f"{path}: its state_dict holds entries that are not tensors")
    missing = sorted(set(own) - set(theirs))
    extra = sorted(set(theirs) - set(own))
    wrong = sorted(k for k in set(own) & set(theirs) if own[k].shape != theirs[k].shape)
    if missing or extra or wrong:
        raise ValueError(
            f"{path}: weights do not fit the model: missing {missing[:3]}, unexpected "
            f"{extra[:3]}, wrong shape {[(k, tuple(theirs[k].shape)) for k in wrong[:3]]}"
        )
    model.load_state_dict(theirs)


def nearest_neighbours(
    pos: torch.Tensor, max_neighbours: int, radius_m: float, group: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each agent's `max_neighbours` nearest others within `radius_m`, as in the training windows.

    pos (A, 2) world positions now. group (A,) long or None: agents see only others of their own
    group (several independent scenes batched as one, e.g. in evaluation). Returns index (A, M)
    long and mask (A, M) bool, nearest first, M = max_neighbours (slots past the available agents
    are masked, their index 0).
    """
    a = pos.shape[0]
    d = torch.cdist(pos, pos)
    d = d + torch.diag(torch.full((a,), float("inf"), dtype=pos.dtype))
    if group is not None:
        d = torch.where(group[:, None] == group[None, :], d, torch.full_like(d, float("inf")))
    k = min(max_neighbours, max(a - 1, 0))
    index = torch.zeros((a, max_neighbours), dtype=torch.long)
    mask = torch.zeros((a, max_neighbours), dtype=torch.bool)
    if k > 0:
        dist, idx = torch.topk(d, k, dim=1, largest=False)  # sorted nearest first
        index[:, :k] = idx
        mask[:, :k] = dist <= radius_m
    return index, mask


def to_frames(xy: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
    """Rotate (..., A, X, 2) vectors of agent a by rot[a] (A, 2, 2) (no translation)."""
    return torch.einsum("aij,...axj->...axi", rot, xy)


class Saved:
    """`save` / `load` for a model class with `KIND`, `VERSION` and `CONFIG` (its config dataclass):
    the file holds kind, version, config, weights and meta; loading checks all of them."""

    KIND: str
    VERSION: int
    CONFIG: type

    def save(self, path: Path, meta: dict[str, Any] | None = None) -> None:
        """Write the weights with kind, version and config (see `load`)."""
        save_model(self, path, self.KIND, self.VERSION, meta)  # type: ignore[arg-type]

    @classmethod
    def load(cls, path: Path) -> Any:
        """Read weights written by `save`; checks kind, version and every parameter's shape."""
        payload = load_payload(path, cls.KIND, cls.VERSION)
        model = cls(model_config(cls.CONFIG, payload, path))  # type: ignore[call-arg]
        load_state(model, payload, path)  # type: ignore[arg-type]
        model.meta = payload["meta"]
        model.eval()  # type: ignore[attr-defined]
        return model
