"""Training NAR and NIAR by maximum likelihood on ETH/UCY windows (seeded, resumable).

One step: a batch drawn with replacement from the training windows by a seeded generator,
rotation augmentation, hindsight goals (the window's end point, sometimes the farther relabel),
AdamW with a short warm-up and a cosine decay, gradient clipping. NAR adds the collision loss;
NIAR drops the goal at random so the same weights serve goal-free (ComputeHumanGoals) and
goal-conditioned use. The validation NLL is measured every `eval_every` steps and the weights with
the best one are what `train` writes.

A checkpoint (every `eval_every` steps and at the end) holds the model, the optimiser, the
generator state, the step and the best weights, so `resume` continues the same run. It is marked
`"kind": "train-checkpoint"` (weights files say "nar" / "niar") and records a SHA-256 of the
training and validation tensors, so resuming from a weights file, an unreadable file, other
settings or other windows (another data directory, another --max-windows) is refused, naming the file.
With `ml_weight` > 0 the loss adds the most-likely trajectory's mean displacement error, and the
weights kept are those with the best validation NLL + ml_weight * ADE. Progress is
reported through a callback, so the caller owns the progress bar (planner/ imports no tqdm).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from planner import atomic
from planner.models import common, data
from planner.models.nar import NAR, NARConfig
from planner.models.niar import NIAR, NIARConfig

MODELS = ("nar", "niar")
CHECKPOINT_KIND = "train-checkpoint"
CHECKPOINT_VERSION = 2  # 2: the kind marker and the windows' fingerprint ("data")
_CHECKPOINT_KEYS = (
    "config",
    "data",
    "model",
    "optimiser",
    "schedule",
    "generator",
    "step",
    "best_nll",
    "best_model",
    "history",
    "seconds",
)


# each model's own defaults where they differ (`TrainConfig.for_model`; `twin train` uses them):
# NIAR is trained on noisy goals and with the most-likely trajectory's ADE in its loss, NAR on
# exact goals by maximum likelihood (planner/weights/README.md says why)
MODEL_DEFAULTS: dict[str, dict[str, Any]] = {
    "nar": {"steps": 6000, "goal_noise_m": 0.0, "ml_weight": 0.0},
    "niar": {"steps": 6000, "goal_noise_m": 0.5, "ml_weight": 1.0},
}


@dataclass(frozen=True)
class TrainConfig:
    """Training settings; stored in checkpoints and in the weights' metadata."""

    model: str = "nar"
    steps: int = 3000
    batch: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    clip_norm: float = 1.0
    seed: int = 0
    # small turns: the agent frame fixes the heading, but only up to the noise of a slow walker's motion
    rotate_max_rad: float = math.pi / 6
    p_far_goal: float = 0.2  # share of farther hindsight goals
    goal_dropout: float = 0.5  # NIAR: share of windows trained goal-free
    # std (m, per axis) of Gaussian noise on the training goals: at run time goals come from
    # ComputeHumanGoals and miss the true end point by about a metre, so a model trained on exact
    # end points only would follow a wrong goal blindly
    goal_noise_m: float = 0.0
    # weight (nats per m) of the most-likely trajectory's mean displacement error added to the NLL
    # (NAR: mean actions fed back, neighbours as recorded; NIAR: z = 0); 0 = maximum likelihood only
    ml_weight: float = 0.0
    collision_weight: float = 1.0  # NAR
    # NIAR: read the tracked velocities (NIARConfig.velocity_input), trained on windows at every
    # phase of the 0.4 s step (`windows_grid_s`)
    tracked_velocity: bool = False
    eval_every: int = 250
    val_windows: int = 2000  # validation subset (fixed, the first ones after a seeded shuffle)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")
        if self.steps < 1 or self.batch < 1 or self.eval_every < 1:
            raise ValueError("steps, batch and eval_every must be >= 1")
        if self.tracked_velocity and self.model != "niar":
            raise ValueError("tracked_velocity is a NIAR input; the NAR reads positions only")

    @property
    def windows_grid_s(self) -> float:
        """The grid the windows are read on (`data.load_windows`): every phase for a model of the
        tracked velocity, the model step otherwise."""
        return data.PHASE_GRID_S if self.tracked_velocity else data.STEP_S

    @classmethod
    def for_model(cls, model: str, **given: Any) -> TrainConfig:
        """`model`'s settings: `given` where not None, else the model's `MODEL_DEFAULTS`, else the
        class defaults."""
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        chosen = {**MODEL_DEFAULTS[model], **{k: v for k, v in given.items() if v is not None}}
        return cls(model=model, **chosen)


@dataclass
class TrainResult:
    """What a run did: final step, losses, best validation NLL, seconds spent in this process."""

    step: int
    train_loss: float
    val_nll: float
    best_val_nll: float
    seconds: float
    history: list[dict[str, float]]


def new_model(cfg: TrainConfig) -> nn.Module:
    """A freshly initialised model of `cfg.model` with the default (shipped) sizes and `cfg`'s inputs."""
    return NAR(NARConfig()) if cfg.model == "nar" else NIAR(NIARConfig(velocity_input=cfg.tracked_velocity))


def batch_loss(
    model: nn.Module, cfg: TrainConfig, batch: dict[str, torch.Tensor], generator: torch.Generator | None
) -> dict[str, torch.Tensor]:
    """Loss terms on one batch. With a generator: augmented training batch; without: plain evaluation
    (end-point goals, NIAR conditioned on them). Returns named terms and their weighted sum "loss"."""
    if generator is not None:
        batch = data.rotate_batch(batch, generator, cfg.rotate_max_rad)
        goal = data.choose_goals(batch, generator, cfg.p_far_goal)
        if cfg.goal_noise_m > 0.0:
            goal = goal + cfg.goal_noise_m * torch.randn(goal.shape, generator=generator)
    else:
        goal = batch["goal"]
    n = goal.shape[0]
    if isinstance(model, NAR):
        terms = model.window_loss(batch, goal)
        terms["loss"] = terms["nll"] + cfg.collision_weight * terms["collision"]
        if cfg.ml_weight > 0.0:
            terms["ml_ade"] = model.window_free_ade(batch, goal)
            terms["loss"] = terms["loss"] + cfg.ml_weight * terms["ml_ade"]
    else:
        if generator is not None:
            has_goal = torch.rand(n, generator=generator) >= cfg.goal_dropout
        else:
            has_goal = torch.ones(n, dtype=torch.bool)
        terms = model.window_loss(batch, goal, has_goal, most_likely=cfg.ml_weight > 0.0)
        terms["loss"] = terms["nll"] + cfg.ml_weight * terms.get("ml_ade", 0.0)
    return terms


@torch.no_grad()
def validation_terms(
    model: nn.Module, cfg: TrainConfig, val: dict[str, torch.Tensor], chunk: int = 1024
) -> dict[str, float]:
    """Mean loss terms on the validation tensors (goals = the windows' end points, no augmentation):
    "nll" (nats per step), "ml_ade" (m, when cfg.ml_weight > 0) and "score" = nll + ml_weight * ml_ade,
    which picks the weights that `train` writes."""
    model.eval()
    totals: dict[str, float] = {}
    count = 0
    n = val["hist"].shape[0]
    for start in range(0, n, chunk):
        part = {k: v[start : start + chunk] for k, v in val.items()}
        m = part["hist"].shape[0]
        terms = batch_loss(model, cfg, part, None)
        for key in ("nll", "ml_ade"):
            if key in terms:
                totals[key] = totals.get(key, 0.0) + float(terms[key]) * m
        count += m
    model.train()
    out = {k: v / max(count, 1) for k, v in totals.items()}
    out["score"] = out["nll"] + cfg.ml_weight * out.get("ml_ade", 0.0)
    return out


def validation_nll(model: nn.Module, cfg: TrainConfig, val: dict[str, torch.Tensor], chunk: int = 1024) -> float:
    """Mean NLL per step (nats) on the validation tensors, goals = the windows' end points."""
    return validation_terms(model, cfg, val, chunk)["nll"]


def _lr_factor(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    progress = (step - cfg.warmup_steps) / max(cfg.steps - cfg.warmup_steps, 1)
    return 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0)))


def _training_tensors(windows: data.Windows, cfg: TrainConfig) -> dict[str, torch.Tensor]:
    keep = ("hist", "hist_valid", "fut", "goal", "goal_far", "nb_hist", "nb_hist_valid", "nb_fut", "nb_fut_valid")
    if cfg.tracked_velocity:  # only then: the windows' fingerprint of other runs stays what it was
        keep += ("vel", "nb_vel")
    t = windows.tensors()
    return {k: t[k] for k in keep}


def windows_fingerprint(*parts: dict[str, torch.Tensor]) -> str:
    """SHA-256 (hex) of tensors dicts (names, shapes, dtypes and bytes): the windows a run trains on."""
    h = hashlib.sha256()
    for part in parts:
        for key in sorted(part):
            a = part[key].contiguous().numpy()
            h.update(f"{key}{a.shape}{a.dtype}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def read_checkpoint(path: Path, cfg: TrainConfig | None = None) -> dict[str, Any]:
    """Read a training checkpoint written by `train` and check it is one (and, with `cfg`, that it was
    written with the same settings but `steps`). ValueError naming `path` otherwise: a missing,
    unreadable or truncated file, a weights file, another format version, other settings."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no training checkpoint there")
    state = common.read_torch_file(path, "training checkpoint")
    if not isinstance(state, dict) or state.get("kind") != CHECKPOINT_KIND:
        held = (
            f" (it holds {state['kind']!r} weights, the output of a run, not its checkpoint)"
            if isinstance(state, dict) and isinstance(state.get("kind"), str)
            else ""
        )
        raise ValueError(
            f"{path}: not a training checkpoint of `twin train`{held}; --resume continues the "
            f"run whose --checkpoint file this is"
        )
    if state.get("version") != CHECKPOINT_VERSION:
        raise ValueError(
            f"{path}: training checkpoint format {state.get('version')}, this code reads "
            f"{CHECKPOINT_VERSION}; start the run again without --resume"
        )
    missing = [k for k in _CHECKPOINT_KEYS if k not in state]
    if missing:
        raise ValueError(f"{path}: not a whole training checkpoint (no {', '.join(missing)})")
    try:
        saved = TrainConfig(**state["config"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: its training settings do not fit this code: {e}") from None
    if cfg is not None and dataclasses.replace(saved, steps=cfg.steps) != cfg:
        raise ValueError(
            f"{path}: was written with other settings ({saved}); resume with the same ones (only --steps may change)"
        )
    return state


def _describe_data(d: dict[str, Any]) -> str:
    info = d.get("described") or {}
    files = info.get("train_files")
    text = f"{d.get('train_windows')} training / {d.get('val_windows')} validation windows"
    if files is not None:
        text += f" from {', '.join(files)} + {', '.join(info.get('val_files') or [])}"
    if "max_windows" in info:
        text += f", --max-windows {'not given' if info['max_windows'] is None else info['max_windows']}"
    return text


def train(
    cfg: TrainConfig,
    train_windows: data.Windows,
    val_windows: data.Windows,
    out: Path,
    checkpoint: Path,
    resume: Path | None = None,
    progress: Callable[[int, dict[str, float]], None] | None = None,
    meta: dict[str, Any] | None = None,
) -> TrainResult:
    """Train `cfg.model` and write the best-validation weights to `out` (see the module docstring).

    `checkpoint` is rewritten every `eval_every` steps; `resume` (a checkpoint) continues a run with
    the same config on the same windows. `progress(step, terms)` is called after every step.
    `meta["data"]` (the CLI's description of the data) is kept in the checkpoint for messages.
    Both output paths are checked before any work (ValueError naming them; they must differ).
    """
    atomic.check_writable(out, "out")
    atomic.check_writable(checkpoint, "checkpoint")
    if common.same_file(out, checkpoint):
        raise ValueError(f"out and checkpoint are the same file ({out}): give them different paths")
    state = read_checkpoint(resume, cfg) if resume is not None else None
    generator = torch.Generator().manual_seed(cfg.seed)
    # torch's default initialisers draw from the global generator: seed it inside a fork, so the
    # caller's random state is left as it was
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = new_model(cfg)
    optimiser = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda s: _lr_factor(cfg, s))
    train_t = _training_tensors(train_windows, cfg)
    order = torch.randperm(len(val_windows), generator=torch.Generator().manual_seed(cfg.seed))
    val_t = {k: v[order[: cfg.val_windows]] for k, v in _training_tensors(val_windows, cfg).items()}
    step, best_nll, best_score, best_state, history, spent = 0, math.inf, math.inf, None, [], 0.0
    data_id = {
        "windows_sha256": windows_fingerprint(train_t, val_t),
        "train_windows": len(train_windows),
        "val_windows": len(val_windows),
        "described": dict((meta or {}).get("data") or {}),
    }
    if state is not None:
        saved = state["data"]
        if not isinstance(saved, dict) or saved.get("windows_sha256") != data_id["windows_sha256"]:
            raise ValueError(
                f"{resume}: was written on other training data ("
                f"{_describe_data(saved if isinstance(saved, dict) else {})}), now "
                f"{_describe_data(data_id)}; resume with the same --data-dir and --max-windows"
            )
        try:
            model.load_state_dict(state["model"])
            optimiser.load_state_dict(state["optimiser"])
            schedule.load_state_dict(state["schedule"])
            generator.set_state(state["generator"])
            step, best_nll, history, spent = state["step"], state["best_nll"], state["history"], state["seconds"]
            best_score = state.get("best_score", best_nll)
            best_state = state["best_model"]
        except (RuntimeError, KeyError, TypeError, ValueError) as e:
            raise ValueError(
                f"{resume}: a damaged training checkpoint ({type(e).__name__}: "
                f"{str(e).splitlines()[0][:200] if str(e) else ''})"
            ) from None
    model.train()
    n = train_t["hist"].shape[0]
    started = time.perf_counter()
    last_loss, val_nll = math.nan, (history[-1]["val_nll"] if history else math.nan)

    def save_checkpoint() -> None:
        common.atomic_save(
            {
                "kind": CHECKPOINT_KIND,
                "version": CHECKPOINT_VERSION,
                "config": dataclasses.asdict(cfg),
                "data": data_id,
                "model": model.state_dict(),
                "optimiser": optimiser.state_dict(),
                "schedule": schedule.state_dict(),
                "generator": generator.get_state(),
                "step": step,
                "best_nll": best_nll,
                "best_score": best_score,
                "best_model": best_state,
                "history": history,
                "seconds": spent + time.perf_counter() - started,
            },
            checkpoint,
        )

    while step < cfg.steps:
        idx = torch.randint(0, n, (cfg.batch,), generator=generator)
        terms = batch_loss(model, cfg, {k: v[idx] for k, v in train_t.items()}, generator)
        optimiser.zero_grad(set_to_none=True)
        terms["loss"].backward()
        nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_norm)
        optimiser.step()
        schedule.step()
        step += 1
        last_loss = float(terms["loss"].detach())
        if step % cfg.eval_every == 0 or step == cfg.steps:
            val = validation_terms(model, cfg, val_t)
            val_nll = val["nll"]
            history.append(
                {"step": step, "train_loss": last_loss, "val_nll": val_nll}
                | ({"val_ml_ade": val["ml_ade"]} if "ml_ade" in val else {})
            )
            if val["score"] < best_score:
                best_score, best_nll, best_state = val["score"], val_nll, copy.deepcopy(model.state_dict())
            save_checkpoint()
        if progress is not None:
            progress(step, {k: float(v.detach()) for k, v in terms.items()} | {"val_nll": val_nll})
    seconds = spent + time.perf_counter() - started
    if best_state is not None:
        model.load_state_dict(best_state)
    info = {
        "train": dataclasses.asdict(cfg),
        "step": step,
        "best_val_nll": best_nll,
        "train_seconds": seconds,
        **(meta or {}),
    }
    model.save(out, info)
    return TrainResult(step, last_loss, val_nll, best_nll, seconds, history)
