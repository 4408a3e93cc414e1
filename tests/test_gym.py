"""The Gymnasium environments (twin/gym.py): the API checker, determinism, vector envs, the same metrics
as `twin run` for the same commands, and the authors' reward worked out by hand."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twin.gym  # noqa: F401  (registers the ids)
from tests.helpers import REPO, require_data_dir, write_people, write_scenario
from twin import scenario
from twin.episode import Episode

DEFAULT = REPO / "scenarios" / "default.yaml"


def _standing(tmp_path: Path, person_xy: tuple[float, float], timeout_s: float = 2.0, tangible: bool = False) -> Path:
    """The robot at the origin facing +x, the goal 5 m ahead, one person standing at person_xy."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    write_people(tmp_path, [(f, 1, *person_xy) for f in range(0, 400, 10)])
    return write_scenario(
        tmp_path,
        f"""
        version: 1
        name: stand
        timeout_s: {timeout_s}
        goal: {{x: 5.0, y: 0.0, tolerance_m: 0.3}}
        people: {{file: people.txt, tangible: {str(tangible).lower()}}}
        planner: {{name: constant, params: {{v_mps: 0.35, w_radps: 0.5}}}}
    """,
    )


def _roll(env: gymnasium.Env, seed: int, steps: int = 12) -> list:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return bool(np.array_equal(a, b))


def test_the_environment_passes_gymnasiums_checker() -> None:
    for kwargs in ({}, {"lidar": True, "steps_per_action": 1}):
        env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=DEFAULT, **kwargs)
        check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert ("scan" in obs) == bool(kwargs) and obs["people"].shape == (5, 8, 2)
        env.close()


def test_the_same_seed_gives_the_same_trajectory_and_another_seed_another() -> None:
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=DEFAULT, lidar=True)
    a, b, c = _roll(env, 3), _roll(env, 3), _roll(env, 4)
    assert _equal(a, b)
    assert not _equal(a[0]["scan"], c[0]["scan"])  # the lidar noise follows the seed
    env.close()


def test_the_episode_metrics_are_twin_runs_for_the_same_commands(tmp_path: Path) -> None:
    # the constant planner's command, (0.35 m/s, 0.5 rad/s), is the action (0.5, 0.5): v_max 0.7, w_max 1
    path = _standing(tmp_path, (2.0, 1.0), timeout_s=6.0, tangible=True)
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=path, steps_per_action=1, end_on_collision=False)
    env.reset(seed=11)
    seed = env.unwrapped._run.episode.scenario.seed
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.array([0.5, 0.5], np.float32))
        n += 1
        if terminated or truncated:
            break
    sc, p = scenario.load(path)
    ran = Episode.build(sc.model_copy(update={"seed": seed}), p, None).run()
    # commands at t = 0, 0.1, ..., 5.9 s; the state at 6 s ends it (twin run's planner is asked once more)
    assert info["end"] == ran.metrics["termination"] == "timeout" and n == 60 and info["t_s"] == pytest.approx(6.0)
    # info leaves out the undefined metrics (None) and gives the error as a line
    defined = {k: v for k, v in ran.metrics.items() if v is not None}
    assert {k: info[k] for k in defined} == defined and ran.metrics["error"] is None and "error" not in info
    env.close()


def test_the_reward_is_the_authors_worked_out_by_hand(tmp_path: Path) -> None:
    # the robot stands still 5 m from its goal (progress 0.5 (1 - 5 / 5) = 0); a person 0.5 m beside it
    # gives the risk term -1.5 (1 - sigmoid(6.8 x 0.1)) + 0.2 = -0.3045; one 1.2 m away would give
    # +0.194, above the 0 it is capped at
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=_standing(tmp_path / "a", (0.0, 0.5)))
    obs, _ = env.reset(seed=0)
    # the person in the robot frame (x forward, y left), seen from t = 0 on (their file starts there: the
    # seven history samples before are unknown, zero and masked), nobody else
    np.testing.assert_allclose(obs["people"][0, -1], [0.0, 0.5], atol=2e-3)
    assert obs["people_mask"][0].tolist() == [0] * 7 + [1] and not obs["people"][0, :7].any()
    assert not obs["people_mask"][1:].any() and not obs["people"][1:].any()
    np.testing.assert_allclose(obs["robot"], [0.0, 0.0, 5.0, 0.0], atol=2e-3)
    _, reward, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
    sigmoid = 1 / (1 + math.exp(-6.8 * 0.1))
    assert reward == pytest.approx(-1.5 * (1 - sigmoid) + 0.2, abs=2e-4) and not (terminated or truncated)
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=_standing(tmp_path / "b", (0.0, 1.2)))
    env.reset(seed=0)
    assert env.step(np.zeros(2, np.float32))[1] == pytest.approx(0.0, abs=2e-4)
    # standing still to the 2 s timeout: the fifth 0.4 s step reaches t = 2 s, which ends it: -77, truncated
    rewards = [env.step(np.zeros(2, np.float32)) for _ in range(4)]
    assert [r[4]["t_s"] for r in rewards] == pytest.approx([0.8, 1.2, 1.6, 2.0])
    assert [r[1:4] for r in rewards][-1] == (-77.0, False, True) and rewards[-1][4]["end"] == "timeout"
    # a person 1 m ahead on the path: the robot drives into them (a centre distance below 0.21 m)
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=_standing(tmp_path / "c", (1.0, 0.0), timeout_s=8.0))
    env.reset(seed=0)
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        if terminated or truncated:
            break
    assert (reward, terminated, info["end"]) == (-25.0, True, "collision") and info["collision_021"]
    assert info["t_s"] == pytest.approx(info["first_collision_021_s"])  # the step ends where it collided
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, np.float32))
    # and with nobody there it reaches the goal: +20
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=_standing(tmp_path / "d", (0.0, 9.0), timeout_s=20.0))
    env.reset(seed=0)
    progress = []
    while True:
        obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        progress.append(reward)
        if terminated or truncated:
            break
    assert (reward, terminated, info["end"]) == (20.0, True, "goal") and info["success"]
    assert np.hypot(*obs["robot"][2:]) <= 0.3  # the observation is the state it ended in, at the goal
    assert all(0 <= r <= 0.5 for r in progress[:-1]) and progress[:-1] == sorted(progress[:-1])


def test_actions_go_through_the_robots_limits(tmp_path: Path) -> None:
    # full reverse and full turn: v is clipped to v_min = 0, w ramps at 3.2 rad/s^2 x 0.1 s per control step
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=_standing(tmp_path, (0.0, 9.0)), steps_per_action=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="the action must be finite"):
        env.step(np.array([np.nan, 0.0], np.float32))
    for k in range(1, 5):
        obs = env.step(np.array([-1.0, 1.0], np.float32))[0]
        applied = env.unwrapped._run.episode.robot._last
        assert applied.v_mps == 0.0 and applied.w_radps == pytest.approx(min(0.32 * k, 1.0), abs=1e-12)
    assert obs["robot"][1] == pytest.approx(0.96, abs=0.05)  # the measured turn rate follows
    env.close()


def test_a_vector_of_two_environments_runs_in_two_processes() -> None:
    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=DEFAULT) for _ in range(2)]
    )
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["people"].shape == (2, 5, 8, 2) and obs["robot"].shape == (2, 4)
        obs, reward, terminated, truncated, _ = envs.step(np.array([[1.0, 0.0], [0.5, -0.5]], np.float32))
        assert reward.shape == (2,) and not terminated.any() and not truncated.any()
        assert not np.array_equal(obs["robot"][0], obs["robot"][1])  # two episodes, two commands
    finally:
        envs.close()


def test_render_gives_the_current_frame(tmp_path: Path) -> None:
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario=DEFAULT, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    first = env.render()
    env.step(np.array([1.0, 0.0], np.float32))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and not np.array_equal(first, frame)
    env.close()


def test_the_bench_environment_replays_a_takeover_of_the_protocol() -> None:
    from twin.bench import episodes, picks, runner, windows

    d = require_data_dir()
    env = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="test", data_dir=d)
    obs, _ = env.reset(seed=0, options={"window": 3, "rep": 1})
    w = windows.split_windows(d, "test")[3]
    ped = picks.pick(w, 0, 1)
    take = episodes.takeover(w, ped, windows.recording_tracks(d, w.file))
    ep = env.unwrapped._run.episode
    assert (ep.scenario.robot.start.x, ep.scenario.robot.start.y) == tuple(take.start_xy)
    assert (ep.scenario.goal.x, ep.scenario.goal.y) == tuple(take.goal_xy) and ped not in ep.people_ids
    # the robot's observed past is the replaced person's: seven samples before the takeover, valid
    assert obs["robot_history_mask"].all() and np.allclose(obs["robot_history"][-1], 0.0, atol=3e-3)
    # a seeded draw from the training recordings, the same for the same seed
    train = gymnasium.make("LoCoBotTwin/UnivBench-v0", data_dir=d)
    a, b = train.reset(seed=5)[0], train.reset(seed=5)[0]
    assert _equal(a, b) and train.unwrapped._run.episode.scenario.people.dataset.startswith(("zara", "univ/"))
    assert ep.scenario.seed == runner.episode_seed(0, 1, w)  # the bench row's own episode
    with pytest.raises(ValueError, match="window 999 is not among"):
        env.reset(options={"window": 999})
    # on the scenes split, zara01's ped 90 walked along the shop front: the robot does not fit there
    scenes = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="scenes", data_dir=d)
    w = windows.split_windows(d, "scenes")[44]
    assert (w.file, w.candidates) == ("zara1/test/crowds_zara01.txt", (90,))
    scenes.reset(seed=0)
    with pytest.raises(twin.gym.CannotStart, match="cannot start: .*robot_inside_obstacle"):
        scenes.reset(options={"window": 44})
    with pytest.raises(RuntimeError, match="call reset"):  # the episode before a refused reset is over
        scenes.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="give window too"):
        scenes.reset(options={"rep": 2})
    for seed in range(20):  # drawn by the environment, such a start is drawn again
        scenes.reset(seed=seed)
    with pytest.raises(ValueError, match="split 'nope'"):
        gymnasium.make("LoCoBotTwin/UnivBench-v0", split="nope", data_dir=d)
