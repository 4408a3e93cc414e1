"""The RL agent's state (planner.rlstate), the policy network's file (planner.models.policy) and the
`policy` planner that runs it (planner.policy), on hand-made observations."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from planner import rlstate
from planner.api import ParameterError, PlannerContext
from planner.models.policy import PolicyConfig, PolicyNet
from planner.registry import make
from tests.helpers import REPO
from tests.planner.toyworld import CONTEXT, LIMITS, Walker, make_obs


def _obs(**kw):
    return make_obs(**{"pose": (1.0, 2.0, math.pi / 2), "velocity": (0.3, -0.2), "goal": (1.0, 7.0), **kw})


def test_state_in_the_robot_frame_nearest_first_within_the_radius():
    # the robot at (1, 2) heading +y: world +y is its forward x, world -x its left y
    walkers = [Walker((1.0, 5.0)), Walker((0.0, 2.0)), Walker((1.0, 8.0)), Walker((4.0, 2.0))]
    s = rlstate.state(_obs(walkers=walkers, t_s=0.4), people=3, radius_m=5.0)
    np.testing.assert_allclose(s["robot"], [0.3, -0.2, 5.0, 0.0], atol=1e-6)
    # distances 3, 1, 6 (beyond 5 m), 3: the nearest (1 m) first, then the two at 3 m in the observation's order
    np.testing.assert_allclose(s["people"][0, -1], [0.0, 1.0], atol=1e-6)  # (0, 2): 1 m to the left
    np.testing.assert_allclose(s["people"][1, -1], [3.0, 0.0], atol=1e-6)  # (1, 5): 3 m ahead
    np.testing.assert_allclose(s["people"][2, -1], [0.0, -3.0], atol=1e-6)  # (4, 2): 3 m to the right
    # seen since t = 0: the two newest of the 8 samples are valid, the rest zero
    assert s["people_mask"].tolist() == [[0] * 6 + [1, 1]] * 3
    assert not s["people"][:, :6].any()
    # no robot history in this observation: zeros, masked
    assert not s["robot_history"].any() and not s["robot_history_mask"].any()


def test_other_history_lengths_are_trimmed_to_the_last_samples_or_padded_in_front():
    o = _obs(walkers=[Walker((1.0, 3.0), (0.0, 0.5))], t_s=2.8)  # seen for all 8 samples
    full = rlstate.state(o)
    short = rlstate.state(o, history_steps=4)
    np.testing.assert_array_equal(short["people"], full["people"][:, -4:])
    np.testing.assert_array_equal(short["people_mask"], full["people_mask"][:, -4:])
    long = rlstate.state(o, history_steps=12)
    np.testing.assert_array_equal(long["people"][:, 4:], full["people"])
    assert not long["people_mask"][:, :4].any() and not long["people"][:, :4].any()
    assert long["robot_history"].shape == (12, 2)


def test_fewer_people_than_slots_leave_zero_masked_slots():
    s = rlstate.state(_obs(walkers=[Walker((1.0, 3.0))], t_s=0.0), people=5)
    assert s["people_mask"].sum() == 1 and s["people_mask"][0, -1] == 1
    assert not s["people"][1:].any()


def test_flat_layout_and_scale():
    s = rlstate.state(_obs(walkers=[Walker((1.0, 3.0))], t_s=0.0), people=5)
    x = rlstate.flat(s)
    assert x.dtype == np.float32 and x.shape == (rlstate.flat_size(5, 8),) == (148,)
    np.testing.assert_allclose(x[:4], [0.3, -0.2, 1.0, 0.0], atol=1e-6)  # goal 5 m ahead / 5 m
    people = x[4 + 24 : 4 + 24 + 80].reshape(5, 8, 2)
    np.testing.assert_allclose(people[0, -1], [0.2, 0.0], atol=1e-6)  # 1 m ahead / 5 m
    assert x[-40:].sum() == 1  # the people's masks last
    # a batch flattens row by row
    batch = {k: np.stack([v, v]) for k, v in s.items()}
    np.testing.assert_array_equal(rlstate.flat(batch), np.stack([x, x]))


def test_mirrored_negates_every_y_and_the_turn_rate():
    s = rlstate.state(_obs(walkers=[Walker((0.0, 3.0))], t_s=0.4), people=2)
    m = rlstate.mirrored(s)
    np.testing.assert_allclose(m["robot"], s["robot"] * [1, -1, 1, -1])
    np.testing.assert_allclose(m["people"][..., 0], s["people"][..., 0])
    np.testing.assert_allclose(m["people"][..., 1], -s["people"][..., 1])
    np.testing.assert_array_equal(m["people_mask"], s["people_mask"])
    assert s["people"][0, -1, 1] != 0  # the test means something: the person is to one side


def _constant_policy(tmp_path, action, **config):
    """A policy file whose network outputs `action` everywhere (zero weights, bias atanh(action))."""
    net = PolicyNet(PolicyConfig(algorithm="td3", hidden=(4,), **config))
    with torch.no_grad():
        for m in net.linears():
            m.weight.zero_()
            m.bias.zero_()
        net.linears()[-1].bias.copy_(torch.atanh(torch.tensor(action, dtype=torch.float32)))
    path = tmp_path / "p.pt"
    net.save(path, {"note": "test"})
    return path


def test_policy_file_round_trip_and_refusals(tmp_path):
    path = _constant_policy(tmp_path, [0.5, -0.25])
    net = PolicyNet.load(path)
    assert net.config == PolicyConfig(algorithm="td3", hidden=(4,)) and net.meta == {"note": "test"}
    with torch.no_grad():
        np.testing.assert_allclose(net(torch.zeros(3, 148)).numpy(), [[0.5, -0.25]] * 3, atol=1e-6)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="bad.pt"):
        PolicyNet.load(bad)
    with pytest.raises(ValueError, match="algorithm"):
        PolicyConfig(algorithm="sac")


def test_policy_planner_holds_each_action_for_its_period(tmp_path):
    path = _constant_policy(tmp_path, [0.5, -0.25])
    planner = make("policy", CONTEXT, weights=str(path))
    planner.reset(0)
    cmd, info = planner.plan(_obs(t_s=0.0))
    assert (cmd.v_mps, cmd.w_radps) == pytest.approx((0.5 * LIMITS.v_max_mps, -0.25 * LIMITS.w_max_radps))
    assert info.diagnostics["action_v"] == pytest.approx(0.5)
    # decisions at control steps 0, 4, 8: the network runs at those only
    calls = []
    forward = planner.net.forward
    planner.net.forward = lambda x: calls.append(1) or forward(x)
    for step in range(1, 9):
        planner.plan(_obs(t_s=step * CONTEXT.control_period_s))
    assert len(calls) == 2  # steps 4 and 8


def test_policy_planner_refusals(tmp_path):
    with pytest.raises(ParameterError, match="weights"):
        make("policy", CONTEXT, weights=str(tmp_path / "missing.pt"))
    with pytest.raises(ParameterError, match="weights"):
        make("policy", CONTEXT)
    path = _constant_policy(tmp_path, [0.1, 0.1], action_period_s=0.25)
    with pytest.raises(ParameterError, match="whole number"):
        make("policy", CONTEXT, weights=str(path))
    path = _constant_policy(tmp_path, [0.1, 0.1])
    with pytest.raises(ParameterError, match="histories"):
        make("policy", PlannerContext(LIMITS, 0.1, history_dt_s=0.2), weights=str(path))


@pytest.mark.parametrize("name", ["td3", "td3-bc", "cql"])
def test_shipped_policies_load_with_torch_alone(name):
    from planner.settings import POLICY_WEIGHTS

    net = PolicyNet.load(POLICY_WEIGHTS[name])
    assert net.config.algorithm == name and net.config.inputs == 148
    assert net.meta["command"].startswith(f"twin train {name}")
    a = make(name, CONTEXT).plan(_obs(walkers=[Walker((1.0, 3.0))], t_s=0.0))[0]
    assert math.isfinite(a.v_mps) and abs(a.w_radps) <= LIMITS.w_max_radps


def test_a_shipped_policy_runs_without_the_rl_libraries():
    # in a fresh interpreter: building and running the planner imports neither RL library
    code = (
        "import sys, numpy as np\n"
        "from planner.registry import make\n"
        "from tests.planner.toyworld import CONTEXT, make_obs\n"
        "p = make('td3-bc', CONTEXT)\n"
        "p.plan(make_obs(pose=(0, 0, 0), velocity=(0, 0), goal=(5, 0)))\n"
        "print(sorted(m for m in ('stable_baselines3', 'd3rlpy', 'gymnasium', 'twin') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == "[]"
