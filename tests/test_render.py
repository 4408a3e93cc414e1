"""Videos: frame counts and sizes of real MP4s decoded back, the robot where its pose says, a log
re-rendered like the live video, both GL backends, clear backend errors, interrupts, and rendering
as a pure observer. Clips are a few seconds at small sizes, so the suite stays fast on 2 cores.

In-process tests use the backend this pytest process loaded (twin makes it EGL on headless
machines); the backend tests run the CLI in child processes with MUJOCO_GL set.
"""

from __future__ import annotations

import colorsys
import inspect
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from tests.helpers import REPO, write_scenario
from twin import cli, gl

SHORT = """\
version: 1
name: clip
timeout_s: 2.0
robot:
  start: {x: 0.5, y: -0.3, yaw_rad: 0.6}
goal: {x: 2.5, y: 1.5}
obstacles:
  - {type: cylinder, center: [1.5, -1.5], radius_m: 0.25, height_m: 0.5}
"""


def _twin(*args: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    full_env = {k: v for k, v in os.environ.items() if k not in ("TWIN_DATA", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "twin.cli", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=full_env,
        timeout=timeout,
    )


def _frames(path: Path) -> np.ndarray:
    """(N, H, W, 3) uint8: every frame of an MP4, decoded by imageio's ffmpeg plugin."""
    return iio.imread(path)


@pytest.fixture(scope="module")
def gl_ready() -> None:
    """This process's GL backend works (in-process rendering tests need it)."""
    try:
        gl.select_backend()
    except gl.GLBackendError as e:
        pytest.fail(f"no OpenGL backend for the in-process video tests: {e}")


# ---- no GL needed -----------------------------------------------------------------------------


def test_sizes_must_be_even_and_options_are_checked() -> None:
    from twin import render

    assert render.even_size(641, 361) == (640, 360)
    assert render.even_size(640, 480) == (640, 480)
    with pytest.raises(ValueError, match="even"):
        render.VideoOptions(width=641)
    with pytest.raises(ValueError, match="overview, topdown, chase"):
        render.VideoOptions(camera="side")
    with pytest.raises(ValueError, match="fps"):
        render.VideoOptions(fps=0)


def test_cli_constants_agree_with_the_renderer_and_the_recorder() -> None:
    # repeated in cli (which must not import mujoco before the GL choice) and render (which must
    # pick the same samples as the log holds, so a re-render shows what the live video showed)
    from twin import recording, render

    assert cli.CAMERAS == render.CAMERAS and cli.DEFAULT_FPS == render.DEFAULT_FPS
    assert cli.DEFAULT_SIZE == (render.VideoOptions().width, render.VideoOptions().height)
    assert render.MAX_SAMPLES == inspect.signature(recording.Recorder).parameters["max_samples"].default


class _FakeRenderer:
    """Stands in for SceneRenderer: records what each frame was asked to show."""

    def __init__(self, fps: float) -> None:
        from twin import render
        from twin.scenario import Goal, Scenario

        self.options = render.VideoOptions(fps=fps, width=32, height=16)
        self.scenario = Scenario(version=1, name="fake", timeout_s=1.0, goal=Goal(x=10.0, y=0.0))
        self.shown: list = []

    def render(self, snap, first, trail_xy, caption):
        self.shown.append((snap, len(trail_xy), caption))
        return np.zeros((16, 32, 3), np.uint8)


class _FakeWriter:
    def __init__(self) -> None:
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        self.frames += 1


def _snap(t: float, x: float, yaw: float, person_heading: float):
    from twin import render

    return render.Snapshot(
        t_s=t,
        base_pos=np.array([x, 0.0, 0.1]),
        base_quat=np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
        velocity=np.array([0.5, 0.0]),
        people_xy=np.array([[x, 2.0]]),
        people_heading_rad=np.array([person_heading]),
        people_visible=np.array([True]),
    )


@pytest.mark.parametrize("fps, expected", [(10.0, 11), (25.0, 26), (4.0, 5), (3.0, 4)])
def test_frames_sample_simulation_time_at_the_video_rate(fps: float, expected: int) -> None:
    # control steps every 0.1 s from 0 to 1.0 s; frame k shows t = k / fps for k / fps <= 1.0:
    # floor(1.0 * fps) + 1 frames (10 fps: 11; 25 fps: 26; 4 fps: 0, .25, .5, .75, 1.0; 3 fps: 4)
    from twin import render

    fake = _FakeRenderer(fps)
    video = render.Video(fake, _FakeWriter(), "fake")
    for i in range(11):
        video.push(_snap(round(0.1 * i, 10), x=0.1 * i, yaw=0.0, person_heading=0.0))
    assert video.finish() == expected == len(fake.shown)
    times = [s.t_s for s, _, _ in fake.shown]
    assert times == pytest.approx([k / fps for k in range(expected)], abs=1e-12)
    # poses are interpolated: the robot moves 1 m/s, so x = t
    assert [s.base_pos[0] for s, _, _ in fake.shown] == pytest.approx(times, abs=1e-12)


def test_interpolation_takes_the_short_way_round() -> None:
    from twin import render

    # yaw 3.0 -> -3.0 rad is a 0.283 rad turn through pi, not 6 rad back through 0
    a, b = _snap(0.0, 0.0, 3.0, 3.0), _snap(0.1, 1.0, -3.0, -3.0)
    mid = render.interpolate(a, b, 0.5)
    assert mid.t_s == pytest.approx(0.05) and mid.base_pos[0] == pytest.approx(0.5)
    assert abs(render.yaw_of(mid.base_quat)) == pytest.approx(math.pi, abs=1e-9)
    assert abs(mid.people_heading_rad[0]) == pytest.approx(math.pi, abs=1e-9)
    assert render.interpolate(a, b, 0.0) is a


def _box(kind: bytes, payload: int) -> bytes:
    return (8 + payload).to_bytes(4, "big") + kind + bytes(payload)


def test_mp4_completeness_check(tmp_path: Path) -> None:
    from twin import render

    good = _box(b"ftyp", 16) + _box(b"mdat", 100) + _box(b"moov", 40)
    cases = {"good": good, "no_index": _box(b"ftyp", 16) + _box(b"mdat", 100), "truncated": good[:-10], "empty": b""}
    for name, payload in cases.items():
        (tmp_path / name).write_bytes(payload)
    assert render.mp4_complete(tmp_path / "good")
    assert not any(render.mp4_complete(tmp_path / n) for n in ("no_index", "truncated", "empty"))


def test_overview_distance_fits_the_points() -> None:
    from twin import render

    pts = np.array([[x, y, z] for x in (-1.0, 11.0) for y in (-3.0, 3.0) for z in (0.0, 1.7)])
    lookat = np.array([5.0, 0.0, 0.0])
    d = render.fit_distance(lookat, 90.0, -50.0, pts, 45.0, 4 / 3)
    forward, up, right = render.camera_axes(90.0, -50.0)

    def max_ndc(dist: float) -> float:
        rel = pts - (lookat - dist * forward)
        depth = rel @ forward
        tan_v = math.tan(math.radians(22.5))
        return max(np.max(np.abs(rel @ right) / (depth * tan_v * 4 / 3)), np.max(np.abs(rel @ up) / (depth * tan_v)))

    assert max_ndc(d) <= 0.92 + 1e-6  # inside the frame with the 8 % margin
    assert max_ndc(0.98 * d) > 0.92  # and no farther than needed


def test_topdown_projection_is_a_map(tmp_path: Path) -> None:
    # the top-down camera is orthographic, world-aligned and centred on the robot: a point at
    # (dx, dy) m from the robot lands at (W/2 + s dx, H/2 - s dy) px with s = H / (2 * 5 m)
    import mujoco

    from twin import render, scenario, world

    sc, _ = scenario.load(write_scenario(tmp_path, SHORT))
    w = world.build(sc, 0)
    model = w.model
    model.vis.global_.fovy = 2 * render.TOPDOWN_HALF_HEIGHT_M  # what SceneRenderer does for topdown
    rig = render.CameraRig("topdown", sc, model.vis.global_.fovy, 640 / 480)
    snap = _snap(0.0, 0.5, 0.6, 0.0)
    scene = mujoco.MjvScene(model, maxgeom=1000)  # abstract visualisation only: no GL
    mujoco.mj_kinematics(model, w.data)
    mujoco.mjv_updateScene(
        model, w.data, mujoco.MjvOption(), None, rig.place(snap, snap), int(mujoco.mjtCatBit.mjCAT_ALL), scene
    )
    pts = np.array([[0.5, 0.0, 0.0], [1.5, -1.5, 0.0], [-2.0, 3.0, 1.0]])
    s = 480 / (2 * render.TOPDOWN_HALF_HEIGHT_M)
    expected = np.stack([320 + s * (pts[:, 0] - 0.5), 240 - s * (pts[:, 1] - 0.0)], axis=1)
    np.testing.assert_allclose(render.project(scene, pts, 640, 480), expected, atol=1e-3)


# ---- rendering in this process ----------------------------------------------------------------


def _episode(path: Path):
    from twin import scenario
    from twin.episode import Episode

    sc, p = scenario.load(path)
    return Episode.build(sc, p, None)


def _default_scenario_text() -> str:
    """scenarios/default.yaml with its crowd file made absolute, so that it loads from any folder."""
    text = (REPO / "scenarios" / "default.yaml").read_text()
    return text.replace("file: crowds/crossing.txt", f"file: {REPO / 'scenarios/crowds/crossing.txt'}")


def _blob_centroid(frame: np.ndarray, near_px: np.ndarray, others_px: list[np.ndarray]) -> tuple[np.ndarray, int]:
    """Centroid (col, row) px and size of the non-floor pixels closer to `near_px` than to any of `others_px`.

    Floor pixels are unsaturated greys between 165 and 228 (the lit checker squares, measured);
    the robot (dark grey shell, aluminium tower top) and the obstacle's lit top fall outside that.
    """
    f = frame.astype(int)
    value, sat = f.max(-1), f.max(-1) - f.min(-1)
    rows, cols = np.nonzero((sat > 40) | (value < 165) | (value > 228))
    px = np.stack([cols + 0.5, rows + 0.5], axis=1)
    d_near = np.linalg.norm(px - near_px, axis=1)
    mine = np.all([d_near < np.linalg.norm(px - o, axis=1) for o in others_px], axis=0) if others_px else d_near >= 0
    return px[mine].mean(axis=0), int(mine.sum())


def test_topdown_video_shows_the_robot_where_its_pose_says(tmp_path: Path, gl_ready: None) -> None:
    from twin import render

    ep = _episode(write_scenario(tmp_path, SHORT))
    poses: list[np.ndarray] = []
    # fps = the control rate, so frame k is control step k; no overlays: only the robot and the
    # obstacle differ from the floor
    opts = render.VideoOptions(camera="topdown", fps=10.0, width=640, height=480, overlays=False)
    out = tmp_path / "topdown.mp4"
    with render.LiveVideo(ep, out, opts) as video:
        result = ep.run(step_observers=(video, lambda v: poses.append(v.world.data.xpos[v.world.base_body].copy())))
    frames = _frames(out)
    duration_s = result.metrics["sim_time_s"]
    assert duration_s == pytest.approx(2.0)
    assert frames.shape == (int(duration_s * 10 + 1e-9) + 1, 480, 640, 3) == (21, 480, 640, 3)
    s = 480 / (2 * render.TOPDOWN_HALF_HEIGHT_M)  # 48 px/m
    centre, obstacle = np.array([320.0, 240.0]), np.array([1.5, -1.5])
    moved = np.linalg.norm(poses[-1][:2] - poses[0][:2])
    assert moved > 0.2  # the robot drove, so the obstacle's place in the image changed
    for k in (0, 10, 20):
        robot_xy = poses[k][:2]
        obstacle_px = centre + s * np.array([1, -1]) * (obstacle - robot_xy)
        robot_c, robot_n = _blob_centroid(frames[k], centre, [obstacle_px])
        obst_c, obst_n = _blob_centroid(frames[k], obstacle_px, [centre])
        # 3 px = 6 cm: the robot's top view is not symmetric about its base origin by up to about
        # 3 cm (tower and arm), and yuv420p with x264 blurs edges by about a pixel
        assert np.linalg.norm(robot_c - centre) <= 3.0, (k, robot_c)
        assert np.linalg.norm(obst_c - obstacle_px) <= 3.0, (k, obst_c, obstacle_px)
        assert 120 < robot_n < 450  # about the 0.356 m disc: pi (0.178 * 48)^2 = 230 px
        assert 300 < obst_n < 700  # the 0.25 m obstacle top: 450 px


def test_person_colours_follow_the_dataset_id() -> None:
    from twin import render

    # id 0: hue 0 at saturation 0.55 and value 0.8 -> (0.8, 0.8 (1 - 0.55), the same, 1)
    np.testing.assert_allclose(render.person_rgba(0), [0.8, 0.36, 0.36, 1.0])
    # id 1: hue 0.618 (a golden-ratio turn), between blue (2/3) and cyan (1/2): blue leads, red is lowest
    r, g, b, _ = render.person_rgba(1)
    assert b == pytest.approx(0.8) and r == pytest.approx(0.36) and 0.36 < g < 0.8
    hues = [colorsys.rgb_to_hsv(*render.person_rgba(i)[:3])[0] for i in range(1, 8)]
    assert min(abs(a - b) for i, a in enumerate(hues) for b in hues[i + 1 :]) > 0.05  # neighbours differ


def test_the_renderer_colours_each_person_by_id(tmp_path: Path, gl_ready: None) -> None:
    from twin import render

    ep = _episode(write_scenario(tmp_path, _default_scenario_text().replace("body: capsule", "body: legged")))
    ids = ep.people_ids
    assert len(ids) >= 2
    opts = render.VideoOptions(camera="chase", width=160, height=120)
    scene = render.SceneRenderer(ep.world, ep.scenario, opts, ids)
    try:
        parts = [part.name for part in ep.world.figure.parts]
        assert parts == ["pelvis", "torso", "head", "leg_l", "leg_r", "arm_l", "arm_r"]
        cloth = ["shirt", "shirt", "skin", "trousers", "trousers", "shirt", "shirt"]
        for geoms, ped_id in zip(ep.world.person_geoms, ids):
            for geom, kind in zip(geoms, cloth):
                np.testing.assert_array_equal(
                    scene.model.geom_rgba[geom], render.person_rgba(int(ped_id), kind).astype(np.float32)
                )
        # a shirt in the person's colour, trousers at half its value, skin the same for everyone
        shirt, trousers = render.person_rgba(1), render.person_rgba(1, "trousers")
        np.testing.assert_allclose(trousers[:3], shirt[:3] / 2)
        np.testing.assert_array_equal(render.person_rgba(1, "skin"), render.person_rgba(7, "skin"))
        # the simulation's model keeps its own colours: the renderer colours a copy
        torso = ep.world.person_geoms[0, 1]
        assert not np.array_equal(ep.world.model.geom_rgba[torso], scene.model.geom_rgba[torso])
    finally:
        scene.close()
    with pytest.raises(ValueError, match="1 people ids for"):
        render.SceneRenderer(ep.world, ep.scenario, opts, ids[:1])


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory: pytest.TempPathFactory, gl_ready: None):
    """The default scenario (people, obstacles, DWA) for 2 s, recorded and filmed in one run."""
    from twin import recording, render

    tmp = tmp_path_factory.mktemp("recorded")
    ep = _episode(write_scenario(tmp, _default_scenario_text().replace("timeout_s: 40.0", "timeout_s: 2.0")))
    opts = render.VideoOptions(camera="overview", fps=10.0, width=320, height=240)
    log = recording.Recorder(tmp / "run.mcap", ep)
    with render.LiveVideo(ep, tmp / "live.mp4", opts) as video:
        result = ep.run(step_observers=(log, video))
    log.finish(result)
    return tmp, opts, result


def test_rendering_does_not_change_the_simulation(tmp_path: Path, recorded_run) -> None:
    tmp, _, filmed = recorded_run
    plain = _episode(tmp / "t.yaml").run()
    assert np.array_equal(plain.final_state, filmed.final_state)  # bit for bit (mjSTATE_INTEGRATION)
    assert plain.metrics == filmed.metrics


def test_log_rerenders_like_the_live_video(tmp_path: Path, recorded_run) -> None:
    from twin import logread, render

    tmp, opts, _ = recorded_run
    log = logread.read_log(tmp / "run.mcap")
    frames = render.render_log(log, tmp_path / "again.mp4", opts)
    live, again = _frames(tmp / "live.mp4"), _frames(tmp_path / "again.mp4")
    assert frames == len(live) == len(again) == 21
    diff = np.abs(live.astype(int) - again.astype(int))
    # The renders differ only where the log rounds (scan ranges are float32 in LaserScan: below a
    # micrometre), so the frames match before encoding and x264 encodes them alike; the tolerance
    # leaves room for a single pixel flipping at an edge and its blur.
    assert diff.mean() < 0.05 and (diff > 24).mean() < 1e-4, (diff.mean(), (diff > 24).mean())


def test_overlays_kept_between_frames_draw_what_a_rebuild_draws(tmp_path: Path, gl_ready: None) -> None:
    # the renderer leaves the overlay geoms in its scene from frame to frame and rewrites only what
    # moved; a renderer that forgets them before every frame rebuilds them all, as it did before
    import mujoco

    from twin import render

    ep = _episode(write_scenario(tmp_path, _default_scenario_text().replace("timeout_s: 40.0", "timeout_s: 1.5")))
    snapshot = render.Snapshots(ep.scenario.lidar_every)
    snaps = []
    ep.run(step_observers=(lambda view: snaps.append(snapshot(view)),))

    class Rebuilding(render.SceneRenderer):
        def render(self, *args):
            self._drawn = None
            return super().render(*args)

    class Frames:
        def __init__(self) -> None:
            self.frames: list[np.ndarray] = []

        def write(self, frame: np.ndarray) -> None:
            self.frames.append(frame)

    opts = render.VideoOptions(camera="chase", fps=25.0, width=160, height=120)
    videos = []
    for kind in (render.SceneRenderer, Rebuilding):
        scene, frames = kind(ep.world, ep.scenario, opts, ep.people_ids), Frames()
        try:
            video = render.Video(scene, frames, "clip")
            for snap in snaps:
                video.push(snap)
            video.finish()
        finally:
            scene.close()
        videos.append(np.array(frames.frames))
    kept, rebuilt = videos
    assert len(kept) == 38 and snaps[-1].samples_world is not None and snaps[-1].scan_hits_world is not None
    assert np.array_equal(kept, rebuilt)

    # something else writing the scene past the model's geoms (here a bare update_scene with the robot's
    # collision group shown: more model geoms) overwrites the goal: the next frame draws everything again
    scene = render.SceneRenderer(ep.world, ep.scenario, opts, ep.people_ids)
    fresh = Rebuilding(ep.world, ep.scenario, opts, ep.people_ids)
    try:
        last, trail = snaps[-1], np.array([s.base_pos[:2] for s in snaps])
        scene.render(last, snaps[0], trail, [])
        option = mujoco.MjvOption()
        option.geomgroup[:] = 1
        scene.renderer.update_scene(scene.data, scene.rig.place(last, snaps[0]), option)
        assert scene.renderer.scene.ngeom > scene._drawn.start  # the goal's slot was written over
        assert np.array_equal(scene.render(last, snaps[0], trail, []), fresh.render(last, snaps[0], trail, []))
    finally:
        scene.close()
        fresh.close()


def test_the_writer_thread_keeps_every_frame_in_order(tmp_path: Path) -> None:
    from twin import render

    levels = np.arange(20, 240, 10, dtype=np.uint8)
    with render.VideoWriter(tmp_path / "grey.mp4", 64, 48, 10.0, crf=0) as writer:
        frame = np.empty((48, 64, 3), np.uint8)
        for level in levels:
            frame[:] = level  # the same array each time: the writer keeps a copy
            writer.write(frame)
    with pytest.raises(ValueError, match="write after close"):
        writer.write(frame)  # would wait for ever on a queue nobody takes from
    means = _frames(tmp_path / "grey.mp4").mean(axis=(1, 2, 3))
    np.testing.assert_allclose(means, levels, atol=2)


def test_an_encoder_failure_reaches_the_caller_and_leaves_no_file(tmp_path: Path) -> None:
    from twin import render

    path = tmp_path / "v.mp4"
    frame = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(OSError):
        with render.VideoWriter(path, 64, 48, 10.0) as writer:
            writer.write(frame)
            writer._gen.gi_frame.f_locals["p"].kill()  # imageio-ffmpeg's ffmpeg process dies
            for _ in range(500):  # the writer thread meets the broken pipe; a later write raises
                writer.write(frame)
                time.sleep(0.01)
    assert not path.exists() and not list(tmp_path.iterdir())  # neither the video nor its temporary file
    # the same failure after the last frame is raised by close()
    writer = render.VideoWriter(path, 64, 48, 10.0)
    writer.write(frame)
    writer._gen.gi_frame.f_locals["p"].kill()
    writer.write(frame)
    with pytest.raises((OSError, RuntimeError)):
        writer.close()
    assert not list(tmp_path.iterdir())


def test_render_of_an_unreadable_log_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the log is read beside the GL probe (a thread): its errors still come out as before
    bad = tmp_path / "run.mcap"
    bad.write_bytes(b"not an mcap file")
    assert cli.main(["render", str(bad), "-o", str(tmp_path / "v.mp4"), "--no-progress"]) == 2
    assert f"error: {bad}: cannot be re-rendered" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


# ---- the CLI, backends, errors, interrupts (child processes) ------------------------------------


def test_run_video_and_render_from_the_command_line(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT)
    out = tmp_path / "out"
    r = _twin(
        "run",
        str(path),
        "--out",
        str(out),
        "--video",
        "--camera",
        "chase",
        "--fps",
        "5",
        "--width",
        "161",
        "--height",
        "121",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert "rendering 160x120 instead of 161x121" in r.stderr  # said, never silent
    assert "video.mp4: 11 frames at 5 fps, 160x120, chase camera" in r.stdout
    assert _frames(out / "video.mp4").shape == (11, 120, 160, 3)  # floor(2.0 s * 5) + 1
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left
    r = _twin(
        "render",
        str(out / "run.mcap"),
        "-o",
        str(tmp_path / "top.mp4"),
        "--camera",
        "topdown",
        "--fps",
        "4",
        "--width",
        "96",
        "--height",
        "64",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert _frames(tmp_path / "top.mp4").shape == (9, 64, 96, 3)  # floor(2.0 s * 4) + 1


def test_video_flags_need_video(tmp_path: Path) -> None:
    r = _twin("run", str(write_scenario(tmp_path, SHORT)), "--out", str(tmp_path / "o"), "--camera", "topdown")
    assert r.returncode == 2 and "--camera applies to videos only; add --video" in r.stderr
    assert not (tmp_path / "o").exists()


def _osmesa_installed() -> bool:
    return gl.probe("osmesa").missing_library is None


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_each_backend_renders_a_clip(tmp_path: Path, backend: str) -> None:
    if backend == "osmesa" and not _osmesa_installed():
        pytest.skip("libOSMesa.so is not installed (Debian: apt-get install libosmesa6; .ci/run installs it)")
    out = tmp_path / "out"
    r = _twin(
        "run",
        str(write_scenario(tmp_path, SHORT)),
        "--out",
        str(out),
        "--no-log",
        "--video",
        "--fps",
        "5",
        "--width",
        "96",
        "--height",
        "64",
        "--no-progress",
        env={"MUJOCO_GL": backend},
    )
    assert r.returncode == 0, r.stderr
    assert f"OpenGL {backend}" in r.stdout
    frames = _frames(out / "video.mp4")
    assert frames.shape == (11, 64, 96, 3) and frames.std() > 5  # a picture, not a blank frame


def _hide_library(tmp_path: Path, name: str) -> dict[str, str]:
    """An environment in which lib<name> cannot be loaded, even where it is installed.

    The dynamic loader searches LD_LIBRARY_PATH before the system directories and stops at the
    first file of the requested name; invalid files under every name PyOpenGL tries (lib<name>.so,
    .so.9 ... .so.0) make each dlopen fail exactly as a missing library does for PyOpenGL.
    """
    fake = tmp_path / f"no_{name}"
    fake.mkdir()
    for so in [f"lib{name}.so"] + [f"lib{name}.so.{i}" for i in range(10)]:
        (fake / so).write_bytes(b"not a shared library")
    return {"LD_LIBRARY_PATH": f"{fake}:{os.environ.get('LD_LIBRARY_PATH', '')}"}


def test_without_egl_the_probe_falls_back_to_osmesa(tmp_path: Path) -> None:
    if not _osmesa_installed():
        pytest.skip("libOSMesa.so is not installed (Debian: apt-get install libosmesa6; .ci/run installs it)")
    env = _hide_library(tmp_path, "EGL")  # MUJOCO_GL unset: twin's default, egl, then osmesa
    out = tmp_path / "out"
    r = _twin(
        "run",
        str(write_scenario(tmp_path, SHORT)),
        "--out",
        str(out),
        "--no-log",
        "--video",
        "--fps",
        "5",
        "--width",
        "96",
        "--height",
        "64",
        "--no-progress",
        env=env,
    )
    assert r.returncode == 0, r.stderr
    assert "egl: libEGL.so cannot be loaded" in r.stderr and "using osmesa instead" in r.stderr
    assert "OpenGL osmesa" in r.stdout and _frames(out / "video.mp4").shape == (11, 64, 96, 3)


@pytest.mark.parametrize("case", ["invalid_value", "osmesa_missing"])
def test_broken_backend_fails_fast_and_clearly_and_physics_runs_anyway(tmp_path: Path, case: str) -> None:
    env = (
        {"MUJOCO_GL": "bogus"}
        if case == "invalid_value"
        else {"MUJOCO_GL": "osmesa", **_hide_library(tmp_path, "OSMesa")}
    )
    path = write_scenario(tmp_path, SHORT)
    t0 = time.monotonic()
    r = _twin("run", str(path), "--out", str(tmp_path / "v"), "--video", "--no-progress", env=env, timeout=60)
    elapsed = time.monotonic() - t0
    assert r.returncode == 2, r.stderr
    assert elapsed < 15, elapsed  # python start-up, one probe, and (osmesa) a probe of the alternative
    if case == "invalid_value":
        assert "MUJOCO_GL='bogus' is not an OpenGL backend" in r.stderr and "egl, osmesa" in r.stderr
    else:
        assert "osmesa: libOSMesa.so cannot be loaded" in r.stderr and "apt-get install libosmesa6" in r.stderr
    assert not (tmp_path / "v").exists()  # nothing written
    r = _twin("run", str(path), "--out", str(tmp_path / "p"), "--no-log", "--no-progress", env=env)
    assert r.returncode == 0, r.stderr  # physics only: GL is never touched
    assert (tmp_path / "p" / "metrics.json").is_file()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_leaves_a_playable_video(tmp_path: Path, signum: int) -> None:
    from twin import render

    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k not in ("TWIN_DATA",)}
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.cli",
            "run",
            str(REPO / "scenarios" / "default.yaml"),
            "--out",
            str(out),
            "--video",
            "--width",
            "160",
            "--height",
            "120",
            "--fps",
            "10",
            "--no-progress",
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".video.mp4.*.tmp")):
            if child.poll() is not None:
                pytest.fail(f"the run ended before its video began: {child.communicate()[1]}")
            assert time.monotonic() < deadline, "no video after 120 s"
            time.sleep(0.1)
        time.sleep(2.0)  # some frames into the 40 s scenario
        child.send_signal(signum)
        _, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 128 + signum, err
    video = out / "video.mp4"
    assert render.mp4_complete(video), err
    frames = _frames(video)
    assert 1 <= len(frames) < 401 and frames.shape[1:] == (120, 160, 3)
    assert not list(out.glob(".*.tmp"))  # neither the video's nor the log's temporary file
