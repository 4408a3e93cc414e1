"""NIAR: the paper's neural inverse autoregressive model (Section "Neural Inverse Autoregressive Model").

An inverse autoregressive flow (Kingma et al. 2016) over the T actions of one person:

    a_t = mu_t(Z_<t, g, o) + L_t(Z_<t, g, o) z_t,   z_1..T iid N(0, I)

so p(a_t | Z_<t, g, o) = N(mu_t, L_t L_t^T), and all T actions of a sample come out of one decoder
pass (causal attention over the noise tokens), which is what makes it fast at planning time.
The encoder is a transformer over the person's observation plus a pooling module over its
neighbours' current states, giving one context vector. The decoder is a causal transformer whose
token t carries z_{t-1} (a learned start token at t = 0), the context, the goal and a position
embedding.

With `velocity_input` the encoder also reads the tracked velocity of the person (on its newest
history token) and of its neighbours (in place of their last 0.4 s displacement): between the
dataset's samples a history sampled 0.4 s apart blurs the segment a person is on, which the
velocity gives exactly. Such a model is trained on windows at every phase of the 0.4 s step
(`planner.models.data.PHASE_GRID_S`); without it the encoder reads positions only.

Goal-free use (ComputeHumanGoals): the same network is trained with the goal dropped at random
(replaced by a learned "no goal" embedding), so `goals=None` gives the goal-free model and a goal
gives the goal-conditioned one, with one set of weights.

Training needs the likelihood of recorded actions, i.e. the noise that produces them:
z_t = L_t^{-1}(a_t - mu_t(Z_<t)), which is sequential in t (`invert`); sampling stays parallel.

Shapes: N windows, O observed steps, T horizon, M neighbour slots, A agents, S samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from planner.models import common
from planner.models.common import POS_SCALE, STEP_SCALE
from planner.models.data import MAX_NEIGHBOURS, NEIGHBOUR_RADIUS_M, OBS_STEPS, PRED_STEPS, STEP_S

KIND = "niar"
VERSION = 1


@dataclass(frozen=True)
class NIARConfig:
    """Sizes of the network (stored with the weights and checked on loading)."""

    d_model: int = 32
    heads: int = 2
    encoder_layers: int = 1
    decoder_layers: int = 1
    pool: int = 32
    obs_steps: int = OBS_STEPS
    horizon: int = PRED_STEPS
    velocity_input: bool = False  # read the tracked velocities (module docstring)


@dataclass(frozen=True)
class NIARScene:
    """The encoded scene of one planning step (A agents)."""

    origin: torch.Tensor  # (A, 2) world positions now
    rot: torch.Tensor  # (A, 2, 2) world -> agent frame
    context: torch.Tensor  # (A, d_model)


class NIAR(common.Saved, nn.Module):
    """Transformer encoder with pooling, causal transformer decoder over latent noise."""

    KIND, VERSION, CONFIG = KIND, VERSION, NIARConfig

    def __init__(self, config: NIARConfig = NIARConfig()) -> None:
        super().__init__()
        self.config = config
        d = config.d_model
        self.token = nn.Linear(7 if config.velocity_input else 5, d)
        self.pos_enc = nn.Parameter(0.02 * torch.randn(config.obs_steps, d))
        self.encoder = common.transformer(d, config.heads, config.encoder_layers)
        self.pool_mlp = nn.Sequential(nn.Linear(4, config.pool), nn.ReLU(), nn.Linear(config.pool, config.pool))
        self.merge = nn.Linear(d + config.pool, d)
        self.goal_embed = nn.Linear(2, d)
        self.no_goal = nn.Parameter(torch.zeros(d))
        self.z_embed = nn.Linear(2, d)
        self.start = nn.Parameter(0.02 * torch.randn(d))
        self.pos_dec = nn.Parameter(0.02 * torch.randn(config.horizon, d))
        self.decoder = common.transformer(d, config.heads, config.decoder_layers)
        self.head = nn.Linear(d, 5)
        causal = torch.triu(torch.full((config.horizon, config.horizon), float("-inf")), diagonal=1)
        self.register_buffer("causal", causal, persistent=False)

    # ---- the network ----

    def context(
        self,
        hist: torch.Tensor,
        valid: torch.Tensor,
        nb_rel: torch.Tensor,
        nb_step: torch.Tensor,
        nb_mask: torch.Tensor,
        vel: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N, d_model) context from the history (N, O, 2) and the neighbours' current relative
        positions and steps (N, M, 2), all in the agent's frame; nb_mask (N, M). With
        `velocity_input`, vel (N, 2) is the agent's tracked velocity (m/s) and nb_step its
        neighbours' tracked velocities times STEP_S; otherwise their last displacements."""
        if self.config.velocity_input:
            if vel is None:
                raise ValueError("this NIAR reads the tracked velocity (velocity_input): give vel")
            own = vel * STEP_S
            e = common.encode_history(self.token, self.pos_enc, self.encoder, hist, valid, own)
        else:
            e = common.encode_history(self.token, self.pos_enc, self.encoder, hist, valid)
            own = common.last_step(hist, valid)
        pooled = common.masked_max(
            self.pool_mlp(torch.cat([nb_rel * POS_SCALE, (nb_step - own[:, None]) * STEP_SCALE], -1)), nb_mask
        )
        return self.merge(torch.cat([e, pooled], -1))

    def conditioning(
        self, context: torch.Tensor, goal: torch.Tensor | None, has_goal: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(N, d) context plus the goal's embedding, or the "no goal" embedding where there is none.

        goal (N, 2) in the agent's frame or None (goal-free); has_goal (N,) bool picks per row.
        """
        if goal is None:
            return context + self.no_goal
        g = self.goal_embed(goal * POS_SCALE)
        if has_goal is not None:
            g = torch.where(has_goal[:, None], g, self.no_goal.expand_as(g))
        return context + g

    def decode(
        self, cond: torch.Tensor, z: torch.Tensor
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """Parameters of the first L conditionals given noise z (N, L, 2) (z_t is used from step t+1 on).

        Returns mu (N, L, 2) and (l11, l21, l22) each (N, L), in metres per step.
        """
        n, length = z.shape[:2]
        # the noise enters squashed: mu_t is then a bounded function of z_<t, so inverting recorded
        # actions (z_t = L^-1 (a_t - mu_t)) cannot feed back into ever larger z
        prev = torch.cat([self.start.expand(n, 1, -1), self.z_embed(3.0 * torch.tanh(z[:, : length - 1] / 3.0))], 1)
        x = prev + self.pos_dec[:length] + cond[:, None]
        x = common.run_transformer(self.decoder, x, causal=self.causal[:length, :length])
        out = self.head(x)
        return out[..., :2] / STEP_SCALE, common.cholesky(out[..., 2:])

    def sample(self, cond: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions (N, T, 2) for noise z (N, T, 2) in one pass, and their log-densities (N, T) (nats).

        z = 0 gives the most likely trajectory of the flow.
        """
        mu, (l11, l21, l22) = self.decode(cond, z)
        actions = mu + common.colour(z, l11, l21, l22)
        # change of variables: log N(a; mu, L L^T) = log N(z; 0, I) - log det L
        return actions, common.standard_log_prob(z) - torch.log(l11) - torch.log(l22)

    def invert(self, cond: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The noise (N, T, 2) that produces `actions` (N, T, 2), and their log-densities (N, T).

        Sequential over t (z_t needs z_<t); differentiable, so it trains by maximum likelihood.
        """
        zs: list[torch.Tensor] = []
        lps: list[torch.Tensor] = []
        T = actions.shape[1]
        for t in range(T):
            prefix = torch.stack(zs + [torch.zeros_like(actions[:, 0])], 1)  # z_<t, and a slot for t
            mu, (l11, l21, l22) = self.decode(cond, prefix)
            args = (mu[:, t], l11[:, t], l21[:, t], l22[:, t])
            zs.append(common.whiten(actions[:, t] - args[0], *args[1:]))
            lps.append(common.gaussian_log_prob(actions[:, t], *args))
        return torch.stack(zs, 1), torch.stack(lps, 1)

    # ---- training ----

    def window_context(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(N, d) context of training windows (neighbours as tracked at the last observed step)."""
        nb_now = batch["nb_hist"][:, :, -1]
        if self.config.velocity_input:
            nb_step, vel = batch["nb_vel"] * STEP_S, batch["vel"]
        else:
            ok = batch["nb_hist_valid"][:, :, -1] & batch["nb_hist_valid"][:, :, -2]
            nb_step = torch.where(ok[..., None], nb_now - batch["nb_hist"][:, :, -2], torch.zeros_like(nb_now))
            vel = None
        return self.context(batch["hist"], batch["hist_valid"], nb_now, nb_step, batch["nb_hist_valid"][:, :, -1], vel)

    def window_loss(
        self, batch: dict[str, torch.Tensor], goal: torch.Tensor, has_goal: torch.Tensor, most_likely: bool = False
    ) -> dict[str, torch.Tensor]:
        """Negative log-likelihood per step (nats) of the recorded actions; goal (N, 2), has_goal (N,).

        With `most_likely`, also "ml_ade": the mean displacement error (m) of the z = 0 trajectory
        (the "most likely" prediction of evaluation), trained when `TrainConfig.ml_weight` > 0.
        """
        cond = self.conditioning(self.window_context(batch), goal, has_goal)
        pos = torch.cat([batch["hist"][:, -1:], batch["fut"]], 1)
        _, lp = self.invert(cond, pos[:, 1:] - pos[:, :-1])
        out = {"nll": -lp.mean()}
        if most_likely:
            actions, _ = self.sample(cond, torch.zeros_like(batch["fut"]))
            out["ml_ade"] = (actions.cumsum(1) + batch["hist"][:, -1:] - batch["fut"]).norm(dim=-1).mean()
        return out

    # ---- inference on a scene ----

    def encode_scene(
        self,
        hist_xy: torch.Tensor,
        hist_valid: torch.Tensor,
        group: torch.Tensor | None = None,
        velocity: torch.Tensor | None = None,
    ) -> NIARScene:
        """Encode A agents (hist_xy (A, O, 2) world, the last sample now and valid).

        group (A,) long or None: agents pool only over others of their own group (see NAR.encode_scene).
        velocity (A, 2) world m/s: the tracked velocities now, read only by a `velocity_input` model
        (which refuses None); a model of positions only ignores them.
        """
        origin = hist_xy[:, -1]
        rot = common.rotations(common.headings(hist_xy, hist_valid))
        local = common.to_frames(hist_xy - origin[:, None], rot)
        local = torch.where(hist_valid[..., None], local, torch.zeros_like(local))
        nb_index, nb_mask = common.nearest_neighbours(origin, MAX_NEIGHBOURS, NEIGHBOUR_RADIUS_M, group)
        vel = None
        if self.config.velocity_input:
            if velocity is None:
                raise ValueError("this NIAR reads the tracked velocity (velocity_input): give velocity")
            step = velocity * STEP_S
            vel = common.to_frames(velocity[:, None], rot)[:, 0]
        else:
            step = common.last_step(hist_xy, hist_valid)
        nb_rel = common.to_frames(origin[nb_index] - origin[:, None], rot)
        nb_step = common.to_frames(step[nb_index], rot)
        return NIARScene(origin, rot, self.context(local, hist_valid, nb_rel, nb_step, nb_mask, vel))

    def sample_scene(
        self, scene: NIARScene, goals: torch.Tensor | None, z: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Trajectories of every agent for noise z (S, T, A, 2); goals (A, 2) world or None (goal-free).

        Returns xy (S, T, A, 2) world positions after steps 1..T and log-densities (S, T, A) per step.
        """
        S, T, A = z.shape[:3]
        goal_local = None
        if goals is not None:
            goal_local = common.to_frames((goals - scene.origin)[:, None], scene.rot)[:, 0]
        cond = self.conditioning(scene.context, goal_local)  # (A, d)
        cond = cond.repeat(S, 1)
        zz = z.permute(0, 2, 1, 3).reshape(S * A, T, 2)
        actions, lp = self.sample(cond, zz)
        local = actions.view(S, A, T, 2).cumsum(2)
        world = common.to_frames(local, scene.rot.transpose(1, 2)) + scene.origin[:, None]
        return world.permute(0, 2, 1, 3), lp.view(S, A, T).permute(0, 2, 1)
