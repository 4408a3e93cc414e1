"""Critics with hand-computed costs (Nav2 style): one context in, a (K,) cost out."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner.api import ParameterError
from planner.costmap import CostmapBuilder
from planner.critics import (
    CollisionCritic,
    CriticContext,
    GoalCritic,
    ImitationCritic,
    MapCritic,
    SocialCritic,
    build_critics,
)
from planner.predict import ConstantVelocity, Prediction
from planner.settings import CollisionParams, CostmapParams, GoalParams, ImitationParams, MapParams, SocialParams


def sig(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def context(
    positions, people=None, goal=(0.0, 0.0), substeps=1, prediction=None, costmap=None, start=(0.0, 0.0), now=None
):
    """positions (K, T, 2) the plans' positions after each step (yaw 0); people (1, T, H, 2)."""
    xy = torch.tensor(positions, dtype=torch.float32)
    k, t_len = xy.shape[:2]
    ppl = torch.zeros(1, t_len, 0, 2) if people is None else torch.tensor(people, dtype=torch.float32)
    now = ppl[0, 0] if now is None else torch.tensor(now, dtype=torch.float32)
    states = torch.cat([xy, torch.zeros(k, t_len, 1)], dim=-1)
    if costmap is None:
        costmap = CostmapBuilder(CostmapParams(), 0.178, 1.0).build(np.zeros(2), np.zeros((0, 2)), None)
    return CriticContext(
        actions=torch.zeros(k, t_len, 2),
        start=torch.tensor([*start, 0.0]),
        states=states,
        people_now=now,
        people=ppl,
        goal=torch.tensor(goal, dtype=torch.float32),
        costmap=costmap,
        prediction=prediction or Prediction(xy=torch.zeros(k, t_len, ppl.shape[2], 2)),
        substeps=substeps,
    )


def test_collision_reward_at_known_distances():
    # the paper's form (at the step end): one person at the origin, robot at 0.2, 0.3 and 0.4 m
    # (three plans, one step each): 1 - sig(35 (d - 0.2)) = sig(0) = 0.5, sig(-3.5) = 0.029312,
    # sig(-7) = 0.00091105; times 1e3
    ctx = context([[[0.2, 0.0]], [[0.0, 0.3]], [[-0.4, 0.0]]], people=[[[[0.0, 0.0]]]], start=(0.2, 0.0))
    critic = CollisionCritic(CollisionParams(continuous=False))
    np.testing.assert_allclose(critic.raw(ctx).numpy(), [0.5, sig(-3.5), sig(-7.0)], rtol=1e-5)
    np.testing.assert_allclose(critic(ctx).numpy(), [500.0, 29.312, 0.91105], rtol=1e-4)
    # a robot standing still: the closest approach within the step is the same distance
    still = context([[[0.0, 0.3]]], people=[[[[0.0, 0.0]]]], start=(0.0, 0.3))
    assert float(CollisionCritic(CollisionParams()).raw(still)[0]) == pytest.approx(sig(-3.5), rel=1e-5)


def test_collision_at_the_closest_approach_within_a_step():
    # the robot crosses from (-1, 0.3) to (1, 0.3) in one step past a person standing at the
    # origin: 1.044 m away at the step end (sig(35 (0.2 - 1.044)) ~ 1e-13), 0.3 m at mid-step
    ctx = context([[[1.0, 0.3]]], people=[[[[0.0, 0.0]]]], start=(-1.0, 0.3))
    assert float(CollisionCritic(CollisionParams(continuous=False)).raw(ctx)[0]) < 1e-10
    assert float(CollisionCritic(CollisionParams()).raw(ctx)[0]) == pytest.approx(sig(-3.5), rel=1e-4)
    # both moving: robot (0, 0) -> (1, 0), person (1, 0.5) -> (0, 0.5): they pass at mid-step,
    # 0.5 m apart (sig(-10.5) = 2.75e-5); at the step end they are 1.118 m apart
    ctx = context([[[1.0, 0.0]]], people=[[[[0.0, 0.5]]]], now=[[1.0, 0.5]], start=(0.0, 0.0))
    assert float(CollisionCritic(CollisionParams()).raw(ctx)[0]) == pytest.approx(sig(-10.5), rel=1e-3)


def test_collision_sums_people_and_steps():
    # two people at 0.2 m from a robot standing still for two steps: 4 x 0.5
    people = [[[[0.2, 0.0], [-0.2, 0.0]], [[0.2, 0.0], [-0.2, 0.0]]]]
    two_steps = context([[[0.0, 0.0], [0.0, 0.0]]], people=people)
    assert float(CollisionCritic(CollisionParams()).raw(two_steps)[0]) == pytest.approx(2.0, rel=1e-5)
    # no people: zero
    assert float(CollisionCritic(CollisionParams()).raw(context([[[0.0, 0.0]]]))[0]) == 0.0


def test_collision_gamma_and_beta():
    ctx = context([[[0.5, 0.0]]], people=[[[[0.0, 0.0]]]], start=(0.5, 0.0))
    critic = CollisionCritic(CollisionParams(gamma_m=0.5, beta_per_m=10.0, weight=2.0))
    assert float(critic(ctx)[0]) == pytest.approx(1.0, rel=1e-5)  # 2 * sig(0)


def _eager_collision(ctx, beta: float, gamma: float, continuous: bool) -> torch.Tensor:
    """CollisionCritic's definition in eager PyTorch, written out plainly (float32 throughout)."""
    k = ctx.states.shape[0]
    r1 = ctx.states[..., :2].unsqueeze(2)  # (K, T, 1, 2)
    r0 = torch.cat([ctx.start[:2].expand(k, 1, 2), ctx.states[:, :-1, :2]], dim=1).unsqueeze(2)
    p1 = ctx.people  # (K', T, H, 2)
    p0 = torch.cat([ctx.people_now.expand(p1.shape[0], 1, *ctx.people_now.shape), p1[:, :-1]], dim=1)
    if continuous:
        o, m = r0 - p0, (r1 - r0) - (p1 - p0)
        tau = (-(o * m).sum(-1) / ((m * m).sum(-1) + 1e-12)).clamp(0.0, 1.0)
        d = torch.linalg.vector_norm(o + m * tau.unsqueeze(-1), dim=-1)
    else:
        d = torch.linalg.vector_norm(r1 - p1, dim=-1)
    return torch.sigmoid(beta * (gamma - d)).sum(dim=(1, 2))


@pytest.mark.parametrize("continuous", [True, False])
@pytest.mark.parametrize(("plans", "shared", "people"), [(800, True, 20), (800, False, 6), (3, True, 1), (5, False, 2)])
def test_the_compiled_collision_cost_is_the_eager_definition(continuous, plans, shared, people):
    # fuzzed plans and people around the robot (distances 0-4 m, some within gamma), a forecast shared
    # by every plan (constant velocity) or one per plan (NAR): equal to float32 rounding
    g = torch.Generator().manual_seed(plans + people)
    t_len = 12
    states = torch.cat([torch.randn(plans, t_len, 2, generator=g), torch.zeros(plans, t_len, 1)], dim=-1)
    ppl = torch.randn(1 if shared else plans, t_len, people, 2, generator=g)
    now = torch.randn(people, 2, generator=g)
    ctx = CriticContext(
        actions=None,
        start=torch.tensor([0.1, -0.2, 0.0]),
        states=states,
        people_now=now,
        people=ppl,
        goal=None,
        costmap=None,
        prediction=None,
        substeps=1,
    )
    for beta, gamma in ((35.0, 0.2), (10.0, 0.5)):
        critic = CollisionCritic(CollisionParams(beta_per_m=beta, gamma_m=gamma, continuous=continuous))
        ours = critic.raw(ctx)
        assert ours.dtype == torch.float32 and ours.shape == (plans,)
        eager = _eager_collision(ctx, beta, gamma, continuous)
        np.testing.assert_allclose(ours.numpy(), eager.numpy(), rtol=1e-5, atol=1e-6)
    if shared:  # the same forecast given once per plan gives the same cost, bit for bit
        per_plan = CriticContext(**{**ctx.__dict__, "people": ppl.expand(plans, -1, -1, -1).contiguous()})
        assert torch.equal(critic.raw(per_plan), critic.raw(ctx))


def test_the_compiled_collision_cost_refuses_shapes_it_cannot_read() -> None:
    from planner.collision_kernel import collision_cost

    states, now = torch.zeros(5, 12, 3), torch.zeros(2, 2)
    for people, people_now in (
        (torch.zeros(3, 12, 2, 2), now),  # 3 forecasts for 5 plans
        (torch.zeros(1, 11, 2, 2), now),  # a step short
        (torch.zeros(1, 12, 2, 2), torch.zeros(3, 2)),  # a person more now
    ):
        with pytest.raises(ValueError, match="do not fit 5 plans of 12 steps"):
            collision_cost(states, torch.zeros(3), people, people_now, 35.0, 0.2, True)


def test_a_plans_collision_cost_does_not_depend_on_its_batch() -> None:
    # the kernel's vector body and its scalar remainder give the same bits: a plan alone, or at any
    # place in a batch of 803, costs the same
    from planner.collision_kernel import collision_cost

    g = torch.Generator().manual_seed(3)
    states = torch.randn(803, 12, 3, generator=g)
    people, now, start = torch.randn(1, 12, 7, 2, generator=g), torch.randn(7, 2, generator=g), torch.zeros(3)
    batch = collision_cost(states, start, people, now, 35.0, 0.2, True)
    for k in (0, 15, 16, 17, 800, 802):
        assert torch.equal(collision_cost(states[k : k + 1], start, people, now, 35.0, 0.2, True), batch[k : k + 1])


def test_the_cached_collision_kernel_is_a_fresh_compile() -> None:
    # it inlines nar_kernel's sigmoid, whose edits numba's on-disk cache of this kernel does not see
    import numba

    from planner import collision_kernel
    from planner.models.nar_kernel import JIT

    fresh = numba.njit(**dict(JIT, cache=False))(collision_kernel._cost.py_func)
    g = np.random.default_rng(0)
    rx, ry = g.normal(size=(2, 13, 70)).astype(np.float32)
    px, py = g.normal(size=(2, 13, 4, 1)).astype(np.float32)
    for continuous in (True, False):
        ours, theirs = np.empty(70, np.float32), np.empty(70, np.float32)
        collision_kernel._cost(rx, ry, px, py, np.float32(35.0), np.float32(7.0), continuous, ours)
        fresh(rx, ry, px, py, np.float32(35.0), np.float32(7.0), continuous, theirs)
        assert np.array_equal(ours, theirs)


def test_map_critic_averages_its_substeps():
    # an obstacle point at (1, 0); one step from (2.54, 0.54) to (-0.5, -0.5) read at two points: half
    # way, (1.02, 0.02), lethal (1000), and at the end, free (0) -> 500. At three points: 1/3 and 2/3
    # of the way, (1.53, 0.19) and (0.51, -0.15), both 0.54 m from the obstacle, in the band,
    # exp(-6 (0.54 - 0.228)) each, and the end free: the mean is 2/3 of that (cells of 5 cm: 10 %)
    costmap = CostmapBuilder(CostmapParams(), 0.178, 1.0).build(np.zeros(2), np.array([[1.02, 0.02]]), None)
    critic = MapCritic(MapParams())
    ctx = context([[[-0.5, -0.5]]], substeps=2, costmap=costmap, start=(2.54, 0.54))
    assert float(critic.raw(ctx)[0]) == pytest.approx(500.0)
    ctx = context([[[-0.5, -0.5]]], substeps=3, costmap=costmap, start=(2.54, 0.54))
    d = math.hypot(2.54 - 3.04 / 3 - 1.02, 0.54 - 1.04 / 3 - 0.02)
    assert float(critic.raw(ctx)[0]) == pytest.approx(2.0 / 3.0 * math.exp(-6.0 * (d - 0.228)), rel=0.1)


def test_goal_critic_sums_distances_over_steps():
    # steps at (3, 4) and (0, 4) from a goal at the origin: 5 + 4 = 9
    ctx = context([[[3.0, 4.0], [0.0, 4.0]]])
    assert float(GoalCritic(GoalParams()).raw(ctx)[0]) == pytest.approx(9.0)


def test_weight_and_power():
    ctx = context([[[3.0, 0.0]]])
    assert float(GoalCritic(GoalParams(weight=2.0, power=2.0))(ctx)[0]) == pytest.approx(18.0)  # 2 * 3^2


def test_map_critic_reads_the_costmap():
    # an obstacle point at (1, 0): the robot centre at (1.1, 0) is within the lethal distance
    # (0.178 + 0.05); at (1.5, 0), 0.5 m away, the band gives exp(-6 (0.5 - 0.228)) = 0.1954
    costmap = CostmapBuilder(CostmapParams(), 0.178, 1.0).build(np.zeros(2), np.array([[1.02, 0.02]]), None)
    ctx = context([[[1.02, 0.07]], [[1.52, 0.02]], [[-0.5, -0.5]]], costmap=costmap)
    cost = MapCritic(MapParams()).raw(ctx).numpy()
    assert cost[0] == pytest.approx(1000.0)
    assert cost[1] == pytest.approx(math.exp(-6.0 * (0.5 - 0.228)), rel=1e-4)
    assert cost[2] == 0.0


def test_imitation_and_social_critics():
    xy = torch.zeros(2, 3, 1, 2)
    xy[1, -1, 0] = torch.tensor([3.0, 4.0])  # plan 1 pushes the person 5 m off their course
    prediction = Prediction(xy=xy, log_likelihood=torch.tensor([-1.5, 2.0]), xy_unconditioned=torch.zeros(3, 1, 2))
    ctx = context([[[0.0, 0.0]] * 3, [[0.0, 0.0]] * 3], prediction=prediction)
    np.testing.assert_allclose(ImitationCritic(ImitationParams()).raw(ctx).numpy(), [1.5, -2.0])
    np.testing.assert_allclose(SocialCritic(SocialParams()).raw(ctx).numpy(), [0.0, 5.0])


class Learned(ConstantVelocity):
    """A stand-in for a learned model: capabilities only (build_critics reads them)."""

    provides_log_likelihood = True
    provides_unconditioned = True


def test_build_critics_resolves_capabilities_once():
    cv = ConstantVelocity(0.4, 12)
    assert [c.name for c in build_critics({}, cv, "t")] == ["map", "collision", "goal"]
    learned = Learned(0.4, 12)
    assert [c.name for c in build_critics({}, learned, "t")] == ["map", "collision", "imitation", "social", "goal"]
    assert [c.name for c in build_critics({"map": {"enabled": False}}, cv, "t")] == ["collision", "goal"]
    with pytest.raises(ParameterError, match="needs a predictor with unconditioned"):
        build_critics({"social": {"enabled": True}}, cv, "t")
    with pytest.raises(ParameterError, match="power must be 1"):
        build_critics({"imitation": {"power": 2.0}}, learned, "t")
    with pytest.raises(ParameterError, match="power must be > 0"):
        build_critics({"goal": {"power": 0.0}}, cv, "t")
    with pytest.raises(ParameterError, match="must be a mapping"):
        build_critics([], cv, "t")  # type: ignore[arg-type]
