"""The takeover: the robot starts where, how and when the replaced person was; everyone else replays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import require_data_dir
from twin.bench import episodes, windows
from twin.people import read_tracks


@pytest.fixture(scope="module")
def data():
    d = require_data_dir()
    ws = windows.file_windows(d, "univ/test/students001.txt")
    return d, ws, read_tracks(d / "univ/test/students001.txt")


def _window(ws, start_frame):
    return next(w for w in ws if w.start_frame == start_frame)


def _raw(tracks, ped, frame):
    """The person's position in the data file at `frame`, read directly from the file's rows."""
    for line in tracks.path.read_text().splitlines():
        f, p, x, y = (float(v) for v in line.split())
        if int(f) == frame and int(p) == ped:
            return np.array([x, y])
    raise AssertionError(f"no row for ped {ped} at frame {frame}")


def test_the_takeover_state_is_the_persons_observed_state(data) -> None:
    _, ws, tracks = data
    w = ws[0]  # students001 frame 0: takeover at frame 70, goal at frame 560
    take = episodes.takeover(w, 4, tracks)
    p5, p6, p7 = (_raw(tracks, 4, f) for f in (50, 60, 70))
    assert np.array_equal(take.start_xy, p7)
    assert np.array_equal(take.observed_xy, np.array([_raw(tracks, 4, 10 * k) for k in range(8)]))
    assert take.yaw_rad == pytest.approx(math.atan2(*(p7 - p6)[::-1]), abs=1e-12)
    assert take.speed_mps == pytest.approx(np.hypot(*(p7 - p6)) / 0.4, abs=1e-12)
    turn = math.atan2(*(p7 - p6)[::-1]) - math.atan2(*(p6 - p5)[::-1])
    assert take.yaw_rate_radps == pytest.approx(turn / 0.4, abs=1e-12)
    assert np.array_equal(take.goal_xy, _raw(tracks, 4, 560))
    path = sum(np.hypot(*(_raw(tracks, 4, 10 * (k + 1)) - _raw(tracks, 4, 10 * k))) for k in range(7, 56))
    assert take.person_path_m == pytest.approx(path, abs=1e-9)


def test_the_episode_starts_at_the_takeover_moving_with_the_person(data) -> None:
    d, ws, tracks = data
    w = ws[0]
    be = episodes.build(w, 4, "constant", {"v_mps": 0.7}, tangible=False, seed=3, data_dir=d, timeout_s=0.4)
    sc, take = be.scenario, be.takeover
    assert (sc.goal.x, sc.goal.y) == tuple(take.goal_xy) and sc.goal.tolerance_m == 0.3
    assert sc.people.exclude_ids == (4,) and not sc.people.tangible and sc.seed == 3
    # the person walked 1.197 m/s at the takeover: the robot starts at its 0.7 m/s limit, turning as they did
    assert take.speed_mps == pytest.approx(1.197, abs=1e-3)
    assert sc.robot.start.v_mps == 0.7 and sc.robot.start.w_radps == take.yaw_rate_radps
    seen = []
    be.episode.run(step_observers=(lambda view: seen.append(view),))
    first = seen[0]
    assert first.t_s == 0.0
    assert first.observation.pose_world == pytest.approx([*take.start_xy, take.yaw_rad], abs=2e-3)
    assert first.observation.velocity == pytest.approx([0.7, take.yaw_rate_radps], abs=1e-9)
    # the replaced person is gone; the others are as recorded at the takeover frame, with their past
    obs = first.observation
    assert 4 not in be.episode.people_ids and 4 not in obs.people_ids
    assert len(obs.people_ids) > 0
    for i, ped in enumerate(obs.people_ids):
        track = tracks.track(int(ped))
        for k in range(8):  # history sample k is frame 10 k: episode time (k - 7) x 0.4 s
            frame = 10 * k
            if frame in track.frames:
                assert obs.people_valid[i, k]
                assert obs.people_xy_world[i, k] == pytest.approx(_raw(tracks, int(ped), frame), abs=1e-9)
            else:
                assert not obs.people_valid[i, k]


def test_the_robots_history_is_the_persons_past_then_its_odometry(data) -> None:
    d, ws, _ = data
    be = episodes.build(ws[0], 4, "constant", {"v_mps": 0.7}, tangible=False, seed=3, data_dir=d, timeout_s=1.2)
    seen = []
    be.episode.run(step_observers=(lambda view: seen.append(view.observation),))
    poses = np.array([o.pose_world[:2] for o in seen])  # the pose at control step i (0.1 s)
    observed = be.takeover.observed_xy  # the person at steps 0..7, 0.4 s apart, the last one the start
    first = seen[0]
    # at the takeover: the person's 7 observed steps before it, then the robot where it starts
    assert first.robot_history_valid.all()
    assert np.array_equal(first.robot_xy_history_world[:7], observed[:7])
    assert np.array_equal(first.robot_xy_history_world[7], poses[0])
    assert first.robot_xy_history_world[7] == pytest.approx(observed[7], abs=2e-3)
    # after k x 0.4 s the last k + 1 samples are the robot's poses at those instants, exactly
    for k in (1, 2, 3):
        obs = seen[4 * k]
        assert obs.t_s == pytest.approx(0.4 * k) and obs.robot_history_valid.all()
        assert np.array_equal(obs.robot_xy_history_world[-(k + 1) :], poses[0 : 4 * k + 1 : 4])
        assert np.array_equal(obs.robot_xy_history_world[: 7 - k], observed[k:7])
    # between those instants the person's last observed step and the first 0.1 s are interpolated
    mid = seen[1].robot_xy_history_world  # t = 0.1: samples at -2.7 .. -0.3 s and now
    assert mid[6] == pytest.approx(observed[6] + 0.25 * (poses[0] - observed[6]), abs=1e-12)  # -0.3 s
    assert np.array_equal(mid[7], poses[1])


def test_a_start_overlapping_a_person_runs_when_people_are_intangible(data) -> None:
    d, ws, tracks = data
    w = _window(ws, 1000)  # ped 360 stands 0.172 m from ped 359 at the takeover (frame 1070)
    assert np.hypot(*(_raw(tracks, 360, 1070) - _raw(tracks, 359, 1070))) == pytest.approx(0.172, abs=1e-3)
    be = episodes.build(w, 359, "constant", {}, tangible=False, seed=0, data_dir=d, timeout_s=0.2)
    m = be.episode.run().metrics
    assert m["error"] is None and m["termination"] == "timeout"
    assert m["collision_021"] and m["first_collision_021_s"] == 0.0


def test_a_start_overlapping_a_tangible_person_is_reported_not_run(data) -> None:
    d, ws, _ = data
    be = episodes.build(_window(ws, 1000), 359, "constant", {}, tangible=True, seed=0, data_dir=d, timeout_s=0.2)
    m = be.episode.run().metrics
    assert m["termination"] == "physics_error" and m["error"]["kind"] == "person_inside_robot"
    assert "360" in m["error"]["message"]


def test_timeouts_and_tolerances_are_the_authors(data) -> None:
    assert episodes.TIMEOUT_S == pytest.approx(26.8) and episodes.PAPER_TIMEOUT_S == pytest.approx(24.4)
    assert episodes.GOAL_TOLERANCE_M == 0.5
    d, ws, _ = data
    be = episodes.build(ws[0], 4, "constant", {}, tangible=False, seed=0, data_dir=d)
    assert be.scenario.timeout_s == pytest.approx(26.8)
    # the replay covers the whole episode: people are replayed to 26.8 s after the takeover
    assert be.episode.replay.end_s == pytest.approx(2.8 + 26.8)


def test_a_person_who_is_not_a_candidate_is_refused(data) -> None:
    _, ws, tracks = data
    w = ws[0]
    other = next(t.ped_id for t in tracks.tracks if t.ped_id not in w.candidates)
    with pytest.raises(ValueError, match="not a candidate"):
        episodes.takeover(w, other, tracks)


def test_a_superposed_window_replays_every_recording_and_replaces_its_person() -> None:
    # a dense-tune window: the scenario lists the six files, the replaced person keeps their renumbered
    # id, and the people on stage at the takeover come from several of the recordings
    d = require_data_dir()
    w = windows.split_windows(d, "tune-dense")[10]  # frame 1660, candidates 30030, 30036, 30037
    be = episodes.build(w, 30036, "constant", {"v_mps": 0.5}, tangible=False, seed=1, data_dir=d, timeout_s=0.4)
    sc = be.scenario
    assert sc.people.dataset == windows.DENSE_TUNE_FILES and sc.people.exclude_ids == (30036,)
    # the takeover is the person's own sample: ped 36 of the fourth file (crowds_zara03) at frame 1730
    zara03 = read_tracks(d / windows.DENSE_TUNE_FILES[3]).track(36)
    assert np.array_equal(be.takeover.start_xy, zara03.xy[np.searchsorted(zara03.frames, 1730)])
    ids = be.episode.people_ids
    assert 30036 not in ids and len({int(i) // 10_000 for i in ids}) >= 3
    result = be.episode.run()
    assert result.metrics["error"] is None
