"""NAR.rollout (compiled: planner/models/nar_kernel.py) is the policy `NAR.step` for every agent and step."""

from __future__ import annotations

import copy

import pytest
import torch

from planner.learned import default_weights
from planner.models import common
from planner.models.nar import NAR, NARConfig, same_without


def reference_rollout(model: NAR, scene, goals, batch, horizon, noise=None, fixed_xy=None, fixed_mask=None):
    """The plain loop over `NAR.step`, batch-major, as the policy is defined and trained."""
    a, k = scene.origin.shape[0], batch
    rot, rot_t = scene.rot, scene.rot.transpose(1, 2)
    pos, step = scene.origin.expand(k, a, 2), scene.step.expand(k, a, 2)
    h, c = scene.h.repeat(k, 1), scene.c.repeat(k, 1)
    nb_mask, m = scene.nb_mask.repeat(k, 1), scene.nb_index.shape[1]
    ll = torch.zeros(k, a)
    out = []
    for t in range(horizon):
        ego = common.to_frames(step[:, :, None], rot)[:, :, 0]
        goal_rel = common.to_frames((goals - pos)[:, :, None], rot)[:, :, 0]
        nb_rel = common.to_frames(pos[:, scene.nb_index] - pos[:, :, None], rot)
        nb_step = common.to_frames(step[:, scene.nb_index] - step[:, :, None], rot)
        h, c, mu, (l11, l21, l22) = model.step(
            h,
            c,
            ego.reshape(k * a, 2),
            goal_rel.reshape(k * a, 2),
            nb_rel.reshape(k * a, m, 2),
            nb_step.reshape(k * a, m, 2),
            nb_mask,
        )
        mu, l11, l21, l22 = mu.view(k, a, 2), l11.view(k, a), l21.view(k, a), l22.view(k, a)
        action = mu if noise is None else mu + common.colour(noise[:, t], l11, l21, l22)
        if fixed_mask is not None:
            planned = common.to_frames((fixed_xy[:, t] - pos)[:, :, None], rot)[:, :, 0]
            action = torch.where(fixed_mask[None, :, None], planned, action)
        ll = ll + common.gaussian_log_prob(action, mu, l11, l21, l22)
        step = common.to_frames(action[:, :, None], rot_t)[:, :, 0]
        pos = pos + step
        out.append(pos)
    return torch.stack(out, 1), ll


def _models() -> list[NAR]:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        fresh = NAR().eval()
    path = default_weights("nar")
    return [fresh] + ([NAR.load(path)] if path.is_file() else [])


def _other_widths() -> list[NAR]:
    """Fresh models whose LSTM input is blocked (more than 32 inputs: widths 16 and 32) or whose
    pooling is narrower than the state (8 and 4): other code paths of the kernel."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(4)
        return [NAR(NARConfig(hidden=h, pool=p)).eval() for h, p in ((16, 16), (32, 32), (8, 4))]


def _fuzzed_scene(seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """Histories (A, 8, 2), validity (A, 8) and goals (A, 2) of a random crowd: 1 to 12 agents,
    packed or spread (spread over 5 m leaves agents without neighbours: empty pools; more than 5
    agents fill the neighbour slots), short histories, people standing still, far goals."""
    g = torch.Generator().manual_seed(seed)
    agents = int(torch.randint(1, 13, (1,), generator=g))
    spread = float(torch.rand(1, generator=g)) * 8.0
    speed = torch.rand(agents, 1, 1, generator=g) * 0.5 * (torch.rand(agents, 1, 1, generator=g) > 0.2)
    hist = torch.cumsum(torch.randn(agents, 8, 2, generator=g) * speed, 1)
    hist = hist + torch.randn(agents, 1, 2, generator=g) * spread
    valid = torch.ones(agents, 8, dtype=torch.bool)
    short = torch.randint(0, 7, (agents,), generator=g) * (torch.rand(agents, generator=g) < 0.3)
    for a in range(agents):
        valid[a, : int(short[a])] = False
    goals = hist[:, -1] + torch.randn(agents, 2, generator=g) * 6.0
    return hist, valid, goals, agents


@pytest.mark.parametrize("seed", range(12))
def test_rollout_equals_the_step_by_step_policy_in_float64(seed: int) -> None:
    _check_against_float64(seed, _models())


@pytest.mark.parametrize("seed", range(3))
def test_rollout_of_other_widths_equals_the_step_by_step_policy_in_float64(seed: int) -> None:
    _check_against_float64(seed, _other_widths())


def _check_against_float64(seed: int, models: list[NAR]) -> None:
    # the compiled float32 rollout against the definition (`NAR.step`, step by step, batch-major)
    # computed in float64: 1e-5 m over the whole horizon, for means, samples, fixed agents and both
    hist, valid, goals, agents = _fuzzed_scene(seed)
    g = torch.Generator().manual_seed(100 + seed)
    k, t = 70, 12  # more than one chunk of plans, the last one partly padding
    fixed = hist[None, None, :, -1] + torch.randn(k, t, agents, 2, generator=g).cumsum(1) * 0.2
    fixed_mask = torch.rand(agents, generator=g) < 0.3
    fixed_mask[0] = True
    noise = torch.randn(k, t, agents, 2, generator=g)
    for model in models:
        exact = copy.deepcopy(model).double()
        with torch.no_grad():
            scene = model.encode_scene(hist, valid)
            scene64 = exact.encode_scene(hist.double(), valid)
            for args in (
                (None, None, None),
                (noise, None, None),
                (None, fixed, fixed_mask),
                (noise, fixed, fixed_mask),
            ):
                xy, ll = model.rollout(scene, goals, k, t, *args)
                args64 = tuple(a.double() if a is not None and a.is_floating_point() else a for a in args)
                want_xy, want_ll = reference_rollout(exact, scene64, goals.double(), k, t, *args64)
                assert xy.shape == (k, t, agents, 2) and ll.shape == (k, agents)
                assert xy.dtype == torch.float32
                assert (xy.double() - want_xy).abs().max() < 1e-5
                torch.testing.assert_close(ll.double(), want_ll, atol=1e-3, rtol=1e-5)
                if args[2] is not None:  # the fixed agents follow their plans
                    assert (xy[:, :, fixed_mask] - fixed[:, :, fixed_mask]).abs().max() < 1e-5


def test_rollout_refuses_a_float64_scene() -> None:
    model = _models()[0]
    hist, valid = _crowd([(0.0, 0.0), (1.0, 0.0)])
    scene = copy.deepcopy(model).double().encode_scene(hist.double(), valid)
    with pytest.raises(TypeError, match="float32"):
        model.rollout(scene, hist[:, -1].double(), 2, 3)


def _crowd(positions: list[tuple[float, float]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Histories of agents walking +x at 0.4 m per step, ending at `positions`."""
    now = torch.tensor(positions)
    hist = now[:, None] + torch.arange(-7, 1, dtype=torch.float32)[None, :, None] * torch.tensor([0.4, 0.0])
    return hist, torch.ones(len(positions), 8, dtype=torch.bool)


def test_same_without_fails_only_where_a_hidden_agent_took_a_full_slot() -> None:
    model = _models()[0]
    alone = lambda n: torch.arange(n) == 0  # noqa: E731 - hide agent 0
    # agent 0 and 5 people within 5 m of each other: without agent 0 each person keeps the other 4
    hist, valid = _crowd([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (0.0, 1.0), (1.0, 1.0), (2.0, 1.0)])
    assert same_without(model.encode_scene(hist, valid), alone(6))
    # 6 people: agent 0 (the nearest to everyone) fills a slot that a 5th person takes without it
    hist, valid = _crowd([(1.0, 0.5), (0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (0.0, 1.0), (1.0, 1.0), (2.0, 1.0)])
    assert not same_without(model.encode_scene(hist, valid), alone(7))
    # the same 6 people with agent 0 far away: nobody's slots change
    hist, valid = _crowd([(30.0, 0.0), (0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (0.0, 1.0), (1.0, 1.0), (2.0, 1.0)])
    assert same_without(model.encode_scene(hist, valid), alone(7))


@pytest.mark.parametrize("agents,spread", [(6, 1.0), (4, 6.0), (3, 0.5)])
def test_the_alone_column_is_the_rollout_of_the_others_alone(agents: int, spread: float) -> None:
    g = torch.Generator().manual_seed(10 + agents)
    hist = torch.cumsum(torch.randn(agents, 8, 2, generator=g) * 0.3, 1)
    hist = hist + torch.randn(agents, 1, 2, generator=g) * spread
    valid = torch.ones(agents, 8, dtype=torch.bool)
    k, t = 70, 12  # the hidden column in the second chunk of plans, as MPPI-NAR's 801st is in its 13th
    fixed = hist[None, None, :, -1] + torch.randn(k, t, agents, 2, generator=g).cumsum(1) * 0.1
    hidden = torch.zeros(agents, dtype=torch.bool)
    hidden[0] = True
    goals = hist[:, -1] + torch.tensor([4.0, -1.0])
    for model in _models():
        with torch.no_grad():
            scene = model.encode_scene(hist, valid)
            assert same_without(scene, hidden)
            xy, ll = model.rollout(scene, goals, k, t, None, fixed, hidden, alone=hidden)
            plain, plain_ll = model.rollout(scene, goals, k, t, None, fixed, hidden)
            # the first columns are untouched, bit for bit
            assert torch.equal(xy[:-1], plain[:-1]) and torch.equal(ll[:-1], plain_ll[:-1])
            without, _ = model.rollout(model.encode_scene(hist[1:], valid[1:]), goals[1:], 1, t)
            torch.testing.assert_close(xy[-1, :, 1:], without[0], atol=2e-5, rtol=0)
            if agents > 2:  # and the robot's presence did move them in the other columns
                assert (plain[-1, :, 1:] - without[0]).abs().max() > 1e-4


def test_alone_must_be_a_bool_mask() -> None:
    model = _models()[0]
    hist, valid = _crowd([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    scene = model.encode_scene(hist, valid)
    with pytest.raises(TypeError, match="alone must be an \\(3,\\) bool mask"):
        model.rollout(scene, hist[:, -1], 2, 3, alone=torch.tensor([0]))


def test_rollout_refuses_inputs_of_the_wrong_shape() -> None:
    # the compiled kernel does not check bounds: a short noise, plan or goals array would be read past
    model = _models()[0]
    hist, valid = _crowd([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    scene = model.encode_scene(hist, valid)
    goals, mask = hist[:, -1], torch.tensor([True, False, False])
    with pytest.raises(ValueError, match=r"goals must be \(3, 2\)"):
        model.rollout(scene, goals[:2], 2, 4)
    with pytest.raises(ValueError, match=r"noise must be \(2, 4, 3, 2\)"):
        model.rollout(scene, goals, 2, 4, torch.zeros(2, 3, 3, 2))
    with pytest.raises(ValueError, match=r"fixed_xy must be \(2, 4, 3, 2\)"):
        model.rollout(scene, goals, 2, 4, None, torch.zeros(2, 3, 3, 2), mask)
    with pytest.raises(TypeError, match="fixed_mask must be an"):
        model.rollout(scene, goals, 2, 4, None, torch.zeros(2, 4, 3, 2), torch.tensor([1, 0, 0]))
