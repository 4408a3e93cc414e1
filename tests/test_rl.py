"""The RL baselines' twin side without the `rl` extra: the offline transitions from the recorded people
(twin.rl.offline), the environment's goal tolerance, and a policy run as a planner in a bench episode
equal to the same policy acting in `twin.gym` (what the planner reads is what the environment showed)."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
import torch

import twin.gym  # noqa: F401  (registers the ids)
from planner import rlstate
from planner.models.policy import PolicyConfig, PolicyNet
from tests.helpers import require_data_dir
from twin.bench import episodes, picks, runner, windows
from twin.rl import offline


@pytest.fixture(scope="module")
def data():
    return require_data_dir()


def _pick(data, i=0):
    window = windows.split_windows(data, "tune")[i]
    return window, picks.pick(window, 0, 0)


def test_a_persons_transitions_are_their_own_steps(data):
    window, ped = _pick(data)
    tracks = windows.recording_tracks(data, window.file)
    take = episodes.takeover(window, ped, tracks)
    track = next(t for t in tracks.tracks if t.ped_id == ped)
    xy = track.xy[np.searchsorted(track.frames, window.start_frame + 10 * np.arange(windows.GOAL_STEP + 1))]
    states, actions, rewards, terminals, end = offline.pick_transitions(data, window, ped)
    k = len(states)
    assert len(actions) == len(rewards) == len(terminals) == k and terminals[-1] and not terminals[:-1].any()
    # each action is the next step: its length / 0.4 s / 0.7 m/s, its turn / 0.4 s / 1 rad/s, clipped
    p = xy[windows.TAKEOVER_STEP - 1 :]
    for j in (0, 5, k - 1):
        step, before = p[j + 2] - p[j + 1], p[j + 1] - p[j]
        v = np.hypot(*step) / 0.4 / 0.7
        w = math.remainder(math.atan2(step[1], step[0]) - math.atan2(before[1], before[0]), 2 * math.pi) / 0.4
        np.testing.assert_allclose(actions[j], np.clip([v, w], -1, 1), atol=1e-9)
    # the state at step j: the goal in the frame of the person heading along their last step
    j = 3
    heading = math.atan2(*(p[j + 1] - p[j])[::-1])
    d = take.goal_xy - p[j + 1]
    goal = [math.cos(heading) * d[0] + math.sin(heading) * d[1], -math.sin(heading) * d[0] + math.cos(heading) * d[1]]
    np.testing.assert_allclose(states[j]["robot"][2:], goal, atol=1e-5)
    # the reward: progress (and the risk term, <= 0) until the end's
    progress = 0.5 * (1 - np.linalg.norm(p[j + 2] - take.goal_xy) / np.linalg.norm(take.start_xy - take.goal_xy))
    assert rewards[j] <= progress + 1e-9
    if end == "goal":
        assert rewards[-1] == 20.0 and np.linalg.norm(p[k + 1] - take.goal_xy) < episodes.GOAL_TOLERANCE_M
    else:
        assert end == "collision" and rewards[-1] == -25.0


def test_the_first_state_is_what_the_environment_observes_at_the_takeover(data):
    window, ped = _pick(data)
    states = offline.pick_transitions(data, window, ped)[0]
    env = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data).unwrapped
    obs, _ = env.reset(options={"window": 0, "rep": 0})
    for key in ("people", "people_mask", "robot_history", "robot_history_mask"):
        np.testing.assert_allclose(obs[key], states[0][key], atol=1e-5, err_msg=key)
    # the robot's measured velocity: its start, within the limits (the physics settles it by a hair)
    np.testing.assert_allclose(obs["robot"], states[0]["robot"], atol=1e-3)
    assert states[0]["people_mask"].any()  # someone is near: the comparison says something


def test_the_transitions_flatten_each_episode_and_its_mirror_image(data):
    chosen = offline.training_picks(data)[:2]
    tr = offline.human_transitions(data, progress=False, picks=chosen)
    plain = offline.human_transitions(data, mirror=False, progress=False, picks=chosen)
    states, actions, rewards, _, _ = offline.pick_transitions(data, *chosen[0])
    k = len(states)
    assert tr.observations.shape == (2 * len(plain.rewards), 148)
    assert tr.episode.tolist() == [0] * k + [1] * k + [2] * (len(plain.rewards) - k) + [3] * (len(plain.rewards) - k)
    np.testing.assert_array_equal(tr.observations[:k], np.stack([rlstate.flat(s) for s in states]))
    mirror = np.stack([rlstate.flat(rlstate.mirrored(s)) for s in states])
    np.testing.assert_array_equal(tr.observations[k : 2 * k], mirror)
    np.testing.assert_allclose(tr.actions[k : 2 * k], actions * [1, -1])
    np.testing.assert_array_equal(tr.rewards[k : 2 * k], rewards.astype(np.float32))
    assert tr.terminals.sum() == 4 and all(tr.terminals[tr.episode == e][-1] for e in range(4))
    assert sum(tr.ends.values()) == 2


def test_a_person_standing_at_the_takeover_starts_in_the_takeovers_frame():
    # standing from step 5 to 7, then walking along +y: the heading before any motion is the takeover's
    # (which the environment's robot starts with; 0 rad, world x, before)
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.4], [0.0, 0.8]])
    walker = offline._Walker(xy, np.array([0.7, 1.0]), takeover_yaw_rad=1.8)
    walker.j = 0
    np.testing.assert_allclose(walker.pose(), [0.0, 0.0, 1.8])
    np.testing.assert_allclose(walker.velocity(), [0.0, 0.0])  # no speed, no turn (the takeover's rule)
    # the first action: 0.4 m in 0.4 s (1 m/s, clipped to 1), turning from 1.8 rad to pi/2 (-0.57 rad/s)
    np.testing.assert_allclose(walker.action(), [1.0, (math.pi / 2 - 1.8) / 0.4])
    walker.j = 2  # half-way through that step: on the line, heading along it
    np.testing.assert_allclose(walker.pose(), [0.0, 0.2, math.pi / 2])


def test_the_transitions_cover_the_training_picks_only(data):
    test_files = set(windows.SPLITS["test"].files)
    chosen = offline.training_picks(data)
    assert chosen and not {w.file for w, _ in chosen} & test_files
    assert all(p in w.candidates for w, p in chosen)


def test_goal_tolerance_ends_the_task_within_it(data):
    env = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data, goal_tolerance_m=0.5).unwrapped
    plain = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data).unwrapped
    for e in (env, plain):
        e.reset(options={"window": 0, "rep": 0})
        # the task's goal where the robot is (the episode's own, 8 m away, does not end): a step of at most
        # 0.7 m/s x 0.4 s leaves it within 0.5 m
        e._goal_xy = e._last_obs.pose_world[:2].copy()
        e._start_xy = e._goal_xy + [8.0, 0.0]  # the progress term's start-to-goal distance
    *_, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated and info["end"] == "goal"
    *_, terminated, truncated, info = plain.step(np.zeros(2))  # its tolerance is the episode's own
    assert not terminated and not truncated and "end" not in info
    low = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data, goal_tolerance_m=0.2).unwrapped
    with pytest.raises(ValueError, match="below the scenario's goal.tolerance_m"):
        low.reset(options={"window": 0, "rep": 0})
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data, goal_tolerance_m=0.0)


def _random_policy(tmp_path):
    torch.manual_seed(3)
    net = PolicyNet(PolicyConfig(algorithm="td3-bc", hidden=(32, 32)))
    with torch.no_grad():
        net.linears()[-1].bias.copy_(torch.tensor([2.0, 0.0]))  # forward mostly, so the episode goes somewhere
    path = tmp_path / "policy.pt"
    net.save(path, {})
    return PolicyNet.load(path), path


def test_the_policy_planner_drives_the_bench_episode_the_environment_ran(data, tmp_path):
    net, path = _random_policy(tmp_path)
    env = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune", data_dir=data).unwrapped
    obs, _ = env.reset(options={"window": 0, "rep": 0})
    seen = []  # the pose after each environment step (4 control steps)
    while True:
        with torch.no_grad():
            a = net(torch.from_numpy(rlstate.flat(obs))).numpy()
        obs, _, terminated, truncated, info = env.step(a)
        seen.append(env._last_obs.pose_world.copy())
        if terminated or truncated:
            break
    assert len(seen) > 10
    window, ped = _pick(data)
    seed = runner.episode_seed(0, 0, window)
    episode = episodes.build(
        window, ped, "policy", {"weights": str(path)}, tangible=False, seed=seed, data_dir=data
    ).episode
    run, driven = episode.start(), []
    while run.observation is not None and len(driven) < len(seen) - 1:  # the env's last step may end early
        for _ in range(4):
            cmd, plan_info = episode.planner.plan(run.observation)
            run.act(cmd, plan_info)
        driven.append(run.observation.pose_world.copy())
    np.testing.assert_array_equal(np.array(driven), np.array(seen[: len(driven)]))
