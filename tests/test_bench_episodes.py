"""The takeover: the robot starts where, how and when the replaced person was; everyone else replays."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.helpers import require_data_dir
from twin import scenes as scenes_mod
from twin.bench import episodes, windows
from twin.people import read_tracks
from twin.scenario import Wall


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


def _ray_to_walls(origin: np.ndarray, angles: np.ndarray, walls) -> np.ndarray:
    """(R,) distance along each 2D ray to the nearest wall segment, a box `thickness` wide and half a
    thickness longer at each end (how the world builds walls); inf where a ray misses them all."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    best = np.full(len(angles), np.inf)
    for wall in walls:
        half_w = wall.thickness_m / 2
        for a, b in zip(np.array(wall.points[:-1]), np.array(wall.points[1:])):
            u = (b - a) / np.linalg.norm(b - a)
            n = np.array([-u[1], u[0]])
            half = np.array([np.linalg.norm(b - a) / 2 + half_w, half_w])
            rel = origin - (a + b) / 2
            o_local, d_local = np.array([rel @ u, rel @ n]), np.stack([d @ u, d @ n], axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):  # the slab method, axis by axis
                t1, t2 = (-half - o_local) / d_local, (half - o_local) / d_local
            near = np.nanmax(np.minimum(t1, t2), axis=1)
            far = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (near <= far) & (near > 0)
            best = np.where(hit, np.minimum(best, near), best)
    return best


def test_a_scenes_window_replays_among_its_recordings_obstacles_and_the_lidar_sees_them() -> None:
    # the same ZARA 01 pick on an empty floor (the tune split) and among the shop front and the car (scenes)
    d = require_data_dir()
    w = next(w for w in windows.split_windows(d, "scenes") if w.file == "zara1/test/crowds_zara01.txt")
    ped = w.candidates[0]
    bare = episodes.build(w, ped, "constant", {}, tangible=False, seed=5, data_dir=d, timeout_s=0.1)
    among = episodes.build(w, ped, "constant", {}, tangible=False, seed=5, data_dir=d, timeout_s=0.1, scenes=True)
    assert bare.scenario.scene is None and among.scenario.scene == "zara1"
    loaded = scenes_mod.load("zara1", d).obstacles
    assert among.episode.scenario.obstacles == loaded and bare.episode.scenario.obstacles == ()
    walls = [o for o in loaded if o.type == "wall"]
    assert len(among.episode.world.obstacle_geoms) == sum(len(w.points) - 1 for w in walls) + len(loaded) - len(walls)
    seen = {}
    for name, be in (("bare", bare), ("among", among)):
        be.episode.run(step_observers=(lambda view, name=name: seen.setdefault(name, view.observation),))
    a, b = seen["bare"], seen["among"]
    assert np.array_equal(a.pose_world, b.pose_world)
    # where a beam (at 0.637 m, below the 1 m walls) meets a wall well before anything the bare scan saw,
    # it returns the wall's distance, worked out from the wall's geometry; elsewhere it is the bare scan's
    x, y, yaw = b.pose_world
    origin = (
        np.array([x, y]) + np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]) @ b.scan_origin_robot
    )
    wall_m = _ray_to_walls(origin, b.scan_angles_rad + yaw, walls)
    in_range = wall_m < among.scenario.lidar.range_max_m - 0.1
    nearer = in_range & (wall_m < a.scan_ranges_m - 0.1)
    farther = wall_m > np.minimum(a.scan_ranges_m, among.scenario.lidar.range_max_m) + 0.1
    assert nearer.sum() > 50  # the shop front fills part of the view
    assert np.abs(b.scan_ranges_m[nearer] - wall_m[nearer]).max() < 0.05  # 5 sigma of the range noise
    assert np.array_equal(b.scan_ranges_m[farther], a.scan_ranges_m[farther])  # same seed, same noise


def test_a_goal_out_of_reach_among_the_obstacles_is_a_pick_that_cannot_start(monkeypatch) -> None:
    # no pick of the shipped data has one (a person's goal is where they walked); a wall laid across the
    # goal makes one: the row says so and nothing runs
    from twin.bench import runner

    d = require_data_dir()
    w = next(w for w in windows.split_windows(d, "scenes") if w.file == "eth/test/biwi_eth.txt")
    (job,) = [j for j in runner.jobs([w], [("constant", {})], seed=0, reps=1, split="scenes")]
    goal = episodes.takeover(w, job.ped_id, windows.recording_tracks(d, w.file)).goal_xy
    real = scenes_mod.load("eth", d)
    wall = Wall(type="wall", points=((goal[0] - 1, goal[1]), (goal[0] + 1, goal[1])), thickness_m=1.0, height_m=1.0)
    monkeypatch.setattr(scenes_mod, "load", lambda name, data_dir: dataclasses.replace(real, obstacles=(wall,)))
    row = runner.run_job(job, d)
    assert row["status"] == "cannot_start" and row["split"] == "scenes"
    assert row["error"]["kind"] == "goal_in_obstacle" and "scene eth.0, a wall" in row["error"]["message"]
    assert "success" not in row
