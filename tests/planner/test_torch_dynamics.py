"""TorchDynamics: DynamicWindowClipping and the rollout in torch, hand-worked and against numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner.api import RobotLimits
from planner.dynamics import clip_sequence, unicycle_rollout
from planner.torch_dynamics import TorchDynamics, arc_command

LIMITS = RobotLimits()  # 0.7 m/s, 1.0 rad/s, 0.5 m/s^2, 3.2 rad/s^2


def t(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


@pytest.mark.parametrize(
    ("step_s", "current", "wanted", "expected"),
    [
        # dt 0.1: v window 0.2 +- 0.05 = [0.15, 0.25], w window 0 +- 0.32: (0.7, 1.0) -> (0.25, 0.32)
        (0.1, (0.2, 0.0), (0.7, 1.0), (0.25, 0.32)),
        # dt 0.4: v window 0.2 +- 0.2 = [0, 0.4]; w window +-1.28 cut by the bound 1.0
        (0.4, (0.2, 0.0), (0.7, 1.0), (0.4, 1.0)),
        # dt 0.4 from (0.65, 0.9): v in [0.45, 0.7] (0.85 cut to 0.7), w in [0.9 - 1.28, 1.0] = [-0.38, 1.0]
        (0.4, (0.65, 0.9), (0.0, -1.0), (0.45, -0.38)),
        # inside the window: unchanged
        (0.4, (0.3, 0.1), (0.35, -0.2), (0.35, -0.2)),
        # pushed beyond the bound (0.9 m/s measured): the window collapses onto v_max
        (0.4, (0.9, 0.0), (0.0, 0.0), (0.7, 0.0)),
        # no reversing: v_min = 0
        (0.4, (0.1, 0.0), (-0.5, 0.0), (0.0, 0.0)),
    ],
)
def test_window_clip_by_hand(step_s, current, wanted, expected):
    dyn = TorchDynamics(LIMITS, step_s)
    out = dyn.clip(t(*wanted), t(*current))
    np.testing.assert_allclose(out.numpy(), expected, atol=1e-6)


def test_clip_broadcasts_per_sample_currents():
    dyn = TorchDynamics(LIMITS, 0.4)
    request = torch.tensor([[0.7, 1.0], [0.7, 1.0]])
    current = torch.tensor([[0.0, 0.0], [0.6, 0.0]])
    np.testing.assert_allclose(dyn.clip(request, current).numpy(), [[0.2, 1.0], [0.7, 1.0]], atol=1e-6)


def test_clip_sequence_by_hand():
    # full speed requested from rest, 0.4 s steps: v climbs by a_max * 0.4 = 0.2 per step: 0.2, 0.4,
    # 0.6, then 0.7 (the bound); w requested +1 then -1: 1.0 (bound), then 1.0 - 1.28 = -0.28
    dyn = TorchDynamics(LIMITS, 0.4)
    request = torch.tensor([[[0.7, 1.0], [0.7, -1.0], [0.7, -1.0], [0.7, -1.0]]])
    out = dyn.clip_sequence(request, torch.zeros(2))
    np.testing.assert_allclose(out[0, :, 0].numpy(), [0.2, 0.4, 0.6, 0.7], atol=1e-6)
    np.testing.assert_allclose(out[0, :, 1].numpy(), [1.0, -0.28, -1.0, -1.0], atol=1e-6)


@pytest.mark.parametrize("current", [(0.3, 0.2), (0.95, -1.4), (0.0, 0.0)])
def test_clip_sequence_matches_numpy_and_keeps_every_limit(current):
    gen = torch.Generator().manual_seed(3)
    request = torch.randn((500, 12, 2), generator=gen) * 2.0
    dyn = TorchDynamics(LIMITS, 0.4)
    out = dyn.clip_sequence(request, t(*current))
    ref = clip_sequence(request.double().numpy(), np.array(current), LIMITS, 0.4)
    np.testing.assert_allclose(out.double().numpy(), ref, atol=1e-6)
    v, w = out[..., 0], out[..., 1]
    eps = 1e-6
    assert v.min() >= -eps and v.max() <= 0.7 + eps and w.abs().max() <= 1.0 + eps
    assert (out[:, 1:, 0] - out[:, :-1, 0]).abs().max() <= 0.5 * 0.4 + eps
    assert (out[:, 1:, 1] - out[:, :-1, 1]).abs().max() <= 3.2 * 0.4 + eps


def test_clip_sequence_takes_per_sample_currents():
    dyn = TorchDynamics(LIMITS, 0.4)
    request = torch.full((2, 3, 2), 0.7)
    out = dyn.clip_sequence(request, torch.tensor([[0.0, 0.0], [0.5, 0.0]]))
    np.testing.assert_allclose(out[:, :, 0].numpy(), [[0.2, 0.4, 0.6], [0.7, 0.7, 0.7]], atol=1e-6)


@pytest.mark.parametrize("method", ["exact", "euler"])
def test_rollout_matches_numpy(method):
    gen = torch.Generator().manual_seed(0)
    actions = torch.rand((50, 12, 2), generator=gen) * torch.tensor([0.7, 2.0]) - torch.tensor([0.0, 1.0])
    state0 = t(1.0, -2.0, 0.7)
    out = TorchDynamics(LIMITS, 0.4, method).rollout(state0, actions)
    ref = unicycle_rollout(state0.double().numpy(), actions.double().numpy(), 0.4, method)
    np.testing.assert_allclose(out.double().numpy(), ref, atol=2e-5)


def test_rollout_quarter_circle_by_hand():
    # v = 0.5, w = 0.5 for pi seconds in 4 steps: a quarter circle of radius 1 to (1, 1), yaw pi/2
    dyn = TorchDynamics(LIMITS, math.pi / 4)
    out = dyn.rollout(torch.zeros(3), torch.full((1, 4, 2), 0.5))
    np.testing.assert_allclose(out[0, -1].numpy(), [1.0, 1.0, math.pi / 2], atol=1e-5)


@pytest.mark.parametrize("method", ["exact", "euler"])
def test_track_follows_a_feasible_straight_path_exactly(method):
    # heading 0.3 rad at 0.5 m/s: every chord is 0.2 m along the heading, so v = 0.2 / 0.4, w = 0
    dyn = TorchDynamics(LIMITS, 0.4, method)
    heading = torch.tensor([math.cos(0.3), math.sin(0.3)])
    waypoints = (torch.arange(1, 7, dtype=torch.float32).view(1, 6, 1) * 0.2 * heading).expand(2, 6, 2)
    out = dyn.track(t(0.0, 0.0, 0.3), t(0.5, 0.0), waypoints)
    np.testing.assert_allclose(out.numpy(), np.tile([0.5, 0.0], (2, 6, 1)), atol=1e-5)  # float32 at 1.2 m
    states = dyn.rollout(t(0.0, 0.0, 0.3), out)
    np.testing.assert_allclose(states[..., :2].numpy(), waypoints.numpy(), atol=1e-6)


def test_track_follows_a_feasible_arc_exactly():
    # 0.3 m/s and 0.5 rad/s held: the waypoints of that arc give back the same action at every step
    dyn = TorchDynamics(LIMITS, 0.4)
    start = t(1.0, -2.0, 2.9)  # yaw near pi: the bearing wraps across +-pi on the way
    waypoints = dyn.rollout(start, torch.full((1, 8, 2), 0.0) + t(0.3, 0.5))[..., :2]
    out = dyn.track(start, t(0.3, 0.5), waypoints)
    np.testing.assert_allclose(out.numpy(), np.tile([0.3, 0.5], (1, 8, 1)), atol=2e-5)


def test_track_by_hand_turns_toward_a_waypoint_beside_it_and_stops_on_one_it_has_reached():
    # at rest at the origin facing +x, a waypoint 0.2 m to the left (d_x = 0: not ahead): a turn on the
    # spot, requested at 2 (pi/2) / 0.4 rad/s, clipped to the bound 1.0 (the window from rest: |w| <= 1.28)
    dyn = TorchDynamics(LIMITS, 0.4)
    out = dyn.track(torch.zeros(3), torch.zeros(2), torch.tensor([[[0.0, 0.2], [0.0, 0.2]]]))
    np.testing.assert_allclose(out[0, 0].numpy(), [0.0, 1.0], atol=1e-6)
    # then at yaw 0.4 it is ahead: bearing pi/2 - 0.4, phi = pi - 0.8, s = 0.2 (phi/2) / sin(phi/2)
    phi = math.pi - 0.8
    s = 0.2 * (phi / 2) / math.sin(phi / 2)
    assert s / 0.4 > 0.2 and phi / 0.4 > 1.0  # beyond the window (v <= 0 + 0.2) and the bound
    np.testing.assert_allclose(out[0, 1].numpy(), [0.2, 1.0], atol=1e-6)
    # on the waypoint already, moving at (0.1, 0.3): a stop, as far as the window allows
    here = dyn.track(torch.zeros(3), t(0.1, 0.3), torch.zeros(1, 1, 2))
    np.testing.assert_allclose(here[0, 0].numpy(), [0.0, 0.0], atol=1e-6)


def test_arc_command_by_hand():
    # a quarter circle of radius 1 through (1, 1) in 0.4 s; straight ahead; behind: a turn on the spot
    cases = torch.tensor([[1.0, 1.0], [0.28, 0.0], [-0.1, -0.1], [0.0, 0.0]], dtype=torch.float64)
    out = arc_command(cases, 0.4).numpy()
    np.testing.assert_allclose(out[0], [math.pi / 2 / 0.4, math.pi / 2 / 0.4])
    np.testing.assert_allclose(out[1], [0.7, 0.0])
    np.testing.assert_allclose(out[2], [0.0, 2 * math.atan2(-0.1, -0.1) / 0.4])
    np.testing.assert_array_equal(out[3], [0.0, 0.0])


def test_shapes_are_checked_at_the_boundary():
    dyn = TorchDynamics(LIMITS, 0.4)
    with pytest.raises(ValueError, match=r"\(K, T, 2\)"):
        dyn.clip_sequence(torch.zeros(5, 2), torch.zeros(2))
    with pytest.raises(ValueError, match="current must have shape"):
        dyn.clip_sequence(torch.zeros(5, 3, 2), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="state0"):
        dyn.rollout(torch.zeros(2), torch.zeros(5, 3, 2))
    with pytest.raises(ValueError, match="method"):
        TorchDynamics(LIMITS, 0.4, "rk4")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="step_s"):
        TorchDynamics(LIMITS, 0.0)


def _eager_clip_sequence(dyn: TorchDynamics, actions: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """The clipping as eager PyTorch clamps (the compiled pass's definition)."""
    out = torch.clamp(actions, min=dyn.bound_lo, max=dyn.bound_hi)
    previous = dyn.clip(out[:, 0], current)
    out[:, 0] = previous
    for step in range(1, actions.shape[1]):
        torch.clamp(out[:, step], min=previous - dyn.reach, max=previous + dyn.reach, out=out[:, step])
        previous = out[:, step]
    return out


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_clip_sequence_is_the_eager_clamps_bit_for_bit(dtype):
    # requests far outside the bounds and within them, currents outside the bounds (a measurement),
    # one current for all and one per sample, a NaN request (NaN from there on, as torch.clamp has it)
    gen = torch.Generator().manual_seed(5)
    dyn = TorchDynamics(LIMITS, 0.4, dtype=dtype)
    request = (torch.randn((300, 12, 2), generator=gen) * torch.tensor([0.8, 2.5])).to(dtype)
    request[7, 4, 1] = float("nan")
    for current in (torch.tensor([0.3, 0.2]), torch.tensor([1.2, -3.0]), torch.randn((300, 2), generator=gen) * 2):
        current = current.to(dtype)
        got = dyn.clip_sequence(request, current)
        want = _eager_clip_sequence(dyn, request, current)
        assert got.dtype == dtype and torch.equal(got.nan_to_num(7.0), want.nan_to_num(7.0))
        assert got[7, 4, 1].isnan() and want[7, 4, 1].isnan()
    assert dyn.clip_sequence(request[:, :0], torch.zeros(2, dtype=dtype)).shape == (300, 0, 2)
    strided, zero = request[:, ::2], torch.zeros(2, dtype=dtype)
    want = _eager_clip_sequence(dyn, strided, zero).nan_to_num(7.0)
    assert torch.equal(dyn.clip_sequence(strided, zero).nan_to_num(7.0), want)


def test_clip_sequence_runs_in_the_dynamics_dtype():
    dyn = TorchDynamics(LIMITS, 0.4)
    with pytest.raises(TypeError, match="float32"):
        dyn.clip_sequence(torch.zeros(3, 4, 2, dtype=torch.float64), torch.zeros(2))
    with pytest.raises(TypeError, match="float32"):
        dyn.clip_sequence(torch.zeros(3, 4, 2), torch.zeros(2, dtype=torch.float64))
    with pytest.raises(ValueError, match="float32 or torch.float64"):
        TorchDynamics(LIMITS, 0.4, dtype=torch.bfloat16)
