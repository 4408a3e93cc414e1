"""NAR: the paper's goal-conditioned neural autoregressive human policy (Section "Neural Autoregressive Model").

    pi(a_t | S_<=t, g, o) = N(mu_t, L_t L_t^T)

Each agent's observation (its 8 observed positions, in its own frame) goes through a transformer
encoder once; its output initialises an LSTM decoder that steps over the horizon. At every step a
pooling module (an MLP on each neighbour's relative position and step, max-pooled, as in
Social GAN) folds the current joint state into the LSTM input, with the agent's last step and its
goal. The head gives the mean and a Cholesky factor of the next action (a displacement over 0.4 s).

Because the rollout is autoregressive over the joint state, any agent's states can be fixed (a
robot plan substituted for one agent): the others respond to it (best response), and the plan's
own log-likelihood under the policy comes out too (phi3). The encoder runs once per planning step
(`encode_scene`); only the decoder runs per sample (`rollout`).

Small on purpose (d_model 32, one encoder layer, LSTM and pooling 8 wide): it trains on CPU cores
and its decoder runs on 800 plans x 6 agents x 12 steps every MPPI-NAR planning step (`rollout`;
benchmarks/learned_planners.py times it, planner/weights/README.md compares widths).

Shapes: N windows, O observed steps, T horizon, M neighbour slots, A agents in a scene, K plans.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from planner.models import common, nar_kernel
from planner.models.common import POS_SCALE, STEP_SCALE
from planner.models.data import MAX_NEIGHBOURS, NEIGHBOUR_RADIUS_M, OBS_STEPS

KIND = "nar"
VERSION = 1


@dataclass(frozen=True)
class NARConfig:
    """Sizes of the network (they are stored with the weights and checked on loading)."""

    d_model: int = 32  # encoder width
    heads: int = 2
    encoder_layers: int = 1
    # LSTM state and pooling width: the rollout is most of MPPI-NAR's plan time and grows with it;
    # 8 validates as well as 32 (planner/weights/README.md, "NAR width")
    hidden: int = 8
    pool: int = 8
    obs_steps: int = OBS_STEPS


@dataclass(frozen=True)
class NARScene:
    """The encoded scene of one planning step (A agents, world frame where not said)."""

    origin: torch.Tensor  # (A, 2) each agent's position now
    rot: torch.Tensor  # (A, 2, 2) world -> agent frame
    h: torch.Tensor  # (A, hidden) decoder state from the encoder
    c: torch.Tensor  # (A, hidden)
    nb_index: torch.Tensor  # (A, M) long: each agent's neighbours (nearest within 5 m now)
    nb_mask: torch.Tensor  # (A, M) bool
    step: torch.Tensor  # (A, 2) last observed displacement (m per step)


def same_without(scene: NARScene, alone: torch.Tensor) -> bool:
    """Whether each agent not in `alone` (A,) bool has, among its neighbours in `scene` less the
    `alone` ones, exactly the neighbours it would have in a scene without them (the nearest 5 within
    5 m of the others). Then `NAR.rollout(..., alone=alone)`'s last column is the others' rollout
    alone. It fails only where someone's 5 slots were full and an `alone` agent took one of them."""
    keep = ~alone
    a_n = int(keep.sum())
    index, mask = common.nearest_neighbours(scene.origin[keep], MAX_NEIGHBOURS, NEIGHBOUR_RADIUS_M)
    without = torch.zeros(a_n, a_n, dtype=torch.int32).scatter_add_(1, index, mask.int()) > 0
    a_all = scene.origin.shape[0]
    joint = torch.zeros(a_all, a_all, dtype=torch.int32).scatter_add_(1, scene.nb_index, scene.nb_mask.int()) > 0
    return bool(torch.equal(joint[keep][:, keep], without))


class NAR(common.Saved, nn.Module):
    """Transformer encoder, pooled LSTM decoder, full-covariance Gaussian head (see module docstring)."""

    KIND, VERSION, CONFIG = KIND, VERSION, NARConfig

    def __init__(self, config: NARConfig = NARConfig()) -> None:
        super().__init__()
        self.config = config
        d = config.d_model
        self.token = nn.Linear(5, d)
        self.pos = nn.Parameter(0.02 * torch.randn(config.obs_steps, d))
        self.encoder = common.transformer(d, config.heads, config.encoder_layers)
        self.init_h = nn.Linear(d, config.hidden)
        self.init_c = nn.Linear(d, config.hidden)
        self.pool_mlp = nn.Sequential(nn.Linear(4, config.pool), nn.ReLU(), nn.Linear(config.pool, config.pool))
        self.cell = nn.LSTMCell(4 + config.pool, config.hidden)
        self.head = nn.Linear(config.hidden, 5)

    # ---- the network ----

    def encode(self, hist: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Initial LSTM state (h, c), each (N, hidden), from histories (N, O, 2) in each agent's frame."""
        e = common.encode_history(self.token, self.pos, self.encoder, hist, valid)
        return torch.tanh(self.init_h(e)), self.init_c(e)

    def step(
        self,
        h: torch.Tensor,
        c: torch.Tensor,
        ego_step: torch.Tensor,
        goal_rel: torch.Tensor,
        nb_rel: torch.Tensor,
        nb_rel_step: torch.Tensor,
        nb_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """One decoder step, everything in the agent's frame (m).

        ego_step (B, 2) the agent's last displacement; goal_rel (B, 2) goal minus position;
        nb_rel, nb_rel_step (B, M, 2) neighbours' position and displacement relative to the agent's;
        nb_mask (B, M). Returns the new (h, c), the action mean (B, 2) and its Cholesky factor
        (l11, l21, l22), each (B,).
        """
        pooled = common.masked_max(
            self.pool_mlp(torch.cat([nb_rel * POS_SCALE, nb_rel_step * STEP_SCALE], -1)), nb_mask
        )
        x = torch.cat([ego_step * STEP_SCALE, goal_rel * POS_SCALE, pooled], -1)
        h, c = self.cell(x, (h, c))
        out = self.head(h)
        return h, c, out[..., :2] / STEP_SCALE, common.cholesky(out[..., 2:])

    # ---- training (teacher forcing on windows) ----

    def _teacher_forced(
        self, batch: dict[str, torch.Tensor], goal: torch.Tensor
    ) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]:
        """Per decoder step t: log-likelihood (N,) of the recorded action, the agent's state (N, 2),
        the action mean (N, 2), the neighbours' next positions (N, M, 2) and their validity (N, M)."""
        hist, valid, fut = batch["hist"], batch["hist_valid"], batch["fut"]
        h, c = self.encode(hist, valid)
        pos = torch.cat([hist[:, -1:], fut], 1)  # (N, T+1, 2) states 0..T
        actions = pos[:, 1:] - pos[:, :-1]  # (N, T, 2)
        ego_steps = torch.cat([common.last_step(hist, valid)[:, None], actions[:, :-1]], 1)
        nb = torch.cat([batch["nb_hist"][:, :, -2:], batch["nb_fut"]], 2)  # (N, M, T+2, 2)
        nbv = torch.cat([batch["nb_hist_valid"][:, :, -2:], batch["nb_fut_valid"]], 2)
        for t in range(fut.shape[1]):
            now = nb[:, :, t + 1]
            step_ok = nbv[:, :, t + 1] & nbv[:, :, t]
            nb_step = torch.where(step_ok[..., None], now - nb[:, :, t], torch.zeros_like(now))
            h, c, mu, (l11, l21, l22) = self.step(
                h,
                c,
                ego_steps[:, t],
                goal - pos[:, t],
                now - pos[:, t, None],
                nb_step - ego_steps[:, t, None],
                nbv[:, :, t + 1],
            )
            yield (
                common.gaussian_log_prob(actions[:, t], mu, l11, l21, l22),
                pos[:, t],
                mu,
                nb[:, :, t + 2],
                nbv[:, :, t + 2],
            )

    def window_loss(
        self, batch: dict[str, torch.Tensor], goal: torch.Tensor, beta: float = 35.0, gamma_m: float = 0.2
    ) -> dict[str, torch.Tensor]:
        """Negative log-likelihood per step (nats) and the collision loss on a batch of windows.

        Teacher forcing: the agent and its neighbours are where the data says at every step. The
        collision loss (Moder et al.'s CoLoss, the same sigmoid as phi2) is
        mean of 1 - sig(beta (|x_{t+1} - x^m_{t+1}| - gamma)) between the predicted mean next
        position and each tracked neighbour's next position.
        goal (N, 2) in the agent's frame. Returns {"nll": (), "collision": ()}.
        """
        fut = batch["fut"]
        ll = torch.zeros((), dtype=fut.dtype)
        coll = torch.zeros((), dtype=fut.dtype)
        n_coll = torch.zeros((), dtype=fut.dtype)
        for lp, pos, mu, nb_next, nb_next_valid in self._teacher_forced(batch, goal):
            ll = ll + lp.sum()
            d = (pos[:, None] + mu[:, None] - nb_next).norm(dim=-1)
            mask = nb_next_valid.to(fut.dtype)
            coll = coll + ((1.0 - torch.sigmoid(beta * (d - gamma_m))) * mask).sum()
            n_coll = n_coll + mask.sum()
        n = fut.shape[0] * fut.shape[1]
        return {"nll": -ll / n, "collision": coll / n_coll.clamp(min=1.0)}

    def window_free_ade(self, batch: dict[str, torch.Tensor], goal: torch.Tensor) -> torch.Tensor:
        """() mean displacement error (m) of the most likely rollout (mean actions, fed back) against the
        recorded future, neighbours as recorded: the "most likely" prediction of evaluation, trained
        directly when `TrainConfig.ml_weight` > 0 (it also counters teacher forcing's exposure bias)."""
        hist, valid, fut = batch["hist"], batch["hist_valid"], batch["fut"]
        h, c = self.encode(hist, valid)
        pos = hist[:, -1]
        ego_step = common.last_step(hist, valid)
        nb = torch.cat([batch["nb_hist"][:, :, -2:], batch["nb_fut"]], 2)
        nbv = torch.cat([batch["nb_hist_valid"][:, :, -2:], batch["nb_fut_valid"]], 2)
        err = torch.zeros((), dtype=fut.dtype)
        for t in range(fut.shape[1]):
            now = nb[:, :, t + 1]
            step_ok = nbv[:, :, t + 1] & nbv[:, :, t]
            nb_step = torch.where(step_ok[..., None], now - nb[:, :, t], torch.zeros_like(now))
            h, c, mu, _ = self.step(
                h, c, ego_step, goal - pos, now - pos[:, None], nb_step - ego_step[:, None], nbv[:, :, t + 1]
            )
            pos = pos + mu
            ego_step = mu
            err = err + (pos - fut[:, t]).norm(dim=-1).mean()
        return err / fut.shape[1]

    def window_nll(self, batch: dict[str, torch.Tensor], goal: torch.Tensor) -> torch.Tensor:
        """(N,) teacher-forced negative log-likelihood per step (nats) of each window (goal (N, 2) agent frame)."""
        lps = [lp for lp, *_ in self._teacher_forced(batch, goal)]
        return -torch.stack(lps, 1).mean(1)

    # ---- inference on a scene ----

    def encode_scene(
        self, hist_xy: torch.Tensor, hist_valid: torch.Tensor, group: torch.Tensor | None = None
    ) -> NARScene:
        """Encode A agents once per planning step.

        hist_xy (A, O, 2) world positions, oldest first, the last one now and valid; hist_valid (A, O).
        Each agent's frame: origin at its position now, x along its heading (from its last motion).
        group (A,) long or None: agents pool only over others of their own group (independent scenes
        batched together, as in evaluation).
        """
        origin = hist_xy[:, -1]
        rot = common.rotations(common.headings(hist_xy, hist_valid))
        local = common.to_frames(hist_xy - origin[:, None], rot)
        local = torch.where(hist_valid[..., None], local, torch.zeros_like(local))
        h, c = self.encode(local, hist_valid)
        nb_index, nb_mask = common.nearest_neighbours(origin, MAX_NEIGHBOURS, NEIGHBOUR_RADIUS_M, group)
        step = common.last_step(hist_xy, hist_valid)
        return NARScene(origin, rot, h, c, nb_index, nb_mask, step)

    @torch.no_grad()
    def rollout(
        self,
        scene: NARScene,
        goals: torch.Tensor,
        batch: int,
        horizon: int,
        noise: torch.Tensor | None = None,
        fixed_xy: torch.Tensor | None = None,
        fixed_mask: torch.Tensor | None = None,
        alone: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Roll the policy over the joint state of all agents, `batch` times in parallel (inference only).

        goals (A, 2) world. noise (K, T, A, 2) standard normal draws (sampled actions
        mu + L z), or None for the most likely actions (the means). fixed_xy (K, T, A, 2) world
        positions after steps 1..T for the agents in fixed_mask (A,) bool (e.g. the robot's plans,
        substituted for its agent): those agents follow them and the others respond.
        Returns xy (K, T, A, 2) world and the log-likelihood (K, A) of each agent's realised actions
        summed over the horizon (for fixed agents: of their plans, phi3).
        alone (A,) bool or None: in the last of the `batch` samples these agents are hidden from
        everyone's pooling, so there the others are rolled out as if they were not in the scene
        (MPPI-NAR's robot-free forecast for phi4 as one more column of its 800-plan rollout, instead
        of a batch-1 rollout of its own with its own per-call overhead). That equals
        `rollout` of a scene encoded without them only where each agent's neighbours without them
        are the ones it would have had (`same_without`); the encoder sees only each agent's own history.

        The same function as calling `step` for every agent and step, compiled
        (`planner.models.nar_kernel`, numba): MPPI-NAR runs it on 800 plans x 6 agents every planning
        step. tests/planner/test_nar_rollout.py holds it to the step-by-step loop over `step` (float64)
        within 1e-5 m. Here the weights are folded for it once per call:
        - the input scales and the biases into the weight matrices, biases as a constant-1 input;
        - the pooling's second bias after the max (max(z) + b = max(z + b));
        - an empty neighbour slot repeats the agent's nearest neighbour instead of being masked (a
          duplicate does not change a max); agents with no neighbour pool to 0 as in `step`;
        - the LSTM gates reordered [i, f, o, g], the input and hidden weights side by side.
        Float32 only (the models' dtype). benchmarks/learned_planners.py times it on the benchmark scene.
        """
        dtype = scene.origin.dtype
        if dtype != torch.float32:
            raise TypeError(f"NAR.rollout runs in float32, got a scene in {dtype}")
        cfg = self.config
        a_n, k_n, m_n = scene.origin.shape[0], batch, scene.nb_index.shape[1]
        hid = cfg.hidden
        k_p = -(-k_n // nar_kernel.LANES) * nar_kernel.LANES
        # the kernel reads these without bounds checks: a wrong shape would read past them
        if tuple(goals.shape) != (a_n, 2):
            raise ValueError(f"goals must be ({a_n}, 2), got {tuple(goals.shape)}")
        if noise is not None and tuple(noise.shape) != (k_n, horizon, a_n, 2):
            raise ValueError(f"noise must be ({k_n}, {horizon}, {a_n}, 2), got {tuple(noise.shape)}")
        if fixed_mask is not None:
            if fixed_mask.dtype != torch.bool or tuple(fixed_mask.shape) != (a_n,):
                raise TypeError(
                    f"fixed_mask must be an ({a_n},) bool mask, got {fixed_mask.dtype} {tuple(fixed_mask.shape)}"
                )
            if fixed_xy is None or tuple(fixed_xy.shape) != (k_n, horizon, a_n, 2):
                got = None if fixed_xy is None else tuple(fixed_xy.shape)
                raise ValueError(f"fixed_xy must be ({k_n}, {horizon}, {a_n}, 2) with fixed_mask, got {got}")

        def arr(t: torch.Tensor) -> np.ndarray:
            return np.ascontiguousarray(t.detach().numpy())

        l1, l2 = self.pool_mlp[0], self.pool_mlp[2]
        w1 = torch.cat([l1.weight[:, :2] * POS_SCALE, l1.weight[:, 2:] * STEP_SCALE, l1.bias[:, None]], 1)
        wih = self.cell.weight_ih
        order = torch.cat([torch.arange(0, 2 * hid), torch.arange(3 * hid, 4 * hid), torch.arange(2 * hid, 3 * hid)])
        w_in = torch.cat(
            [
                wih[:, :2] * STEP_SCALE,
                wih[:, 2:4] * POS_SCALE,
                wih[:, 4:],
                self.cell.weight_hh,
                (self.cell.bias_ih + self.cell.bias_hh)[:, None],
            ],
            1,
        )[order]
        nb_flat = torch.where(scene.nb_mask, scene.nb_index, scene.nb_index[:, :1])
        pool_scale = scene.nb_mask.any(1).to(dtype)
        last, last_nb, last_scale = -1, nb_flat, pool_scale
        if alone is not None:
            if alone.dtype != torch.bool or alone.shape != (a_n,):
                raise TypeError(f"alone must be an ({a_n},) bool mask, got {alone.dtype} {tuple(alone.shape)}")
            # the last column: a slot holding a hidden agent repeats one of the agent's visible
            # neighbours instead (a duplicate does not change the max); none visible pools to 0
            hidden = alone[nb_flat]  # (A, M)
            last_scale = (scene.nb_mask & ~alone[scene.nb_index]).any(1).to(dtype)
            slots = torch.arange(m_n).expand(a_n, m_n)
            substitute = torch.where(hidden, (~hidden).to(torch.int8).argmax(1, keepdim=True), slots)
            last, last_nb = k_n - 1, torch.gather(nb_flat, 1, substitute)
        chunks = k_p // nar_kernel.LANES

        def by_chunk(t: torch.Tensor) -> np.ndarray:
            """(K, T, X, 2) -> (C, T, 2, X, LANES), the padding plans zero."""
            padded = torch.zeros((k_p,) + t.shape[1:], dtype=dtype)
            padded[:k_n] = t
            return arr(padded.view(chunks, nar_kernel.LANES, *t.shape[1:]).permute(0, 2, 4, 3, 1))

        noise_p = np.empty((0, horizon, 2, a_n, nar_kernel.LANES), np.float32) if noise is None else by_chunk(noise)
        fixed_of = np.full(a_n, -1, np.int32)
        if fixed_mask is None:
            fixed_p = np.empty((chunks, horizon, 2, 0, nar_kernel.LANES), np.float32)
        else:
            fixed = torch.nonzero(fixed_mask).reshape(-1)
            fixed_of[fixed.numpy()] = np.arange(len(fixed), dtype=np.int32)
            fixed_p = by_chunk(torch.index_select(fixed_xy, 2, fixed))
        out = np.empty((chunks, horizon, 2, a_n, nar_kernel.LANES), np.float32)
        ll = np.empty((chunks, a_n, nar_kernel.LANES), np.float32)
        nar_kernel.kernel(hid, cfg.pool, m_n)(
            arr(scene.origin),
            arr(scene.step),
            arr(scene.rot[:, 0, 0]),
            arr(scene.rot[:, 0, 1]),
            arr(scene.h),
            arr(scene.c),
            arr(goals.to(dtype)),
            arr(nb_flat.to(torch.int32)),
            arr(pool_scale),
            arr(last_nb.to(torch.int32)),
            arr(last_scale),
            last,
            arr(w1),
            arr(l2.weight),
            arr(l2.bias),
            arr(w_in),
            arr(self.head.weight),
            arr(self.head.bias),
            noise_p,
            fixed_of,
            fixed_p,
            out,
            ll,
        )
        xy = np.empty((k_n, horizon, a_n, 2), np.float32)
        xy_ll = np.empty((k_n, a_n), np.float32)
        nar_kernel.by_plan(out, ll, k_n, xy, xy_ll)
        return torch.from_numpy(xy), torch.from_numpy(xy_ll)
