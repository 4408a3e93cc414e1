"""Bench metrics on hand-made episodes: goal spans, collisions at instants vs steps, FB and maxFB."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.bench import metrics, stats
from twin.episode import EpisodeResult


def _record(points: list[tuple[float, float]], nearest: list[float] | None = None) -> metrics.Recorder:
    """A record at 0.1 s control steps: robot centres `points`, nearest-person distances `nearest`."""
    rec = metrics.Recorder()
    for k, p in enumerate(points):
        rec.t_s.append(round(0.1 * k, 9))
        rec.xy.append(np.array(p, dtype=float))
        rec.nearest_m.append(math.inf if nearest is None else nearest[k])
    return rec


def _result(**over) -> EpisodeResult:
    m = {
        "collision_021": False,
        "collision_031": False,
        "min_person_distance_m": None,
        "success": False,
        "person_contact": False,
        "obstacle_contact": False,
        "termination": "timeout",
        "sim_time_s": 0.0,
        "steps": 0,
    }
    m.update(over)
    return EpisodeResult(metrics=m, final_state=np.zeros(1), plan_ms=[1.0, 2.0, 3.0, 4.0])


def test_fb_is_the_path_at_the_instants_over_the_persons_path() -> None:
    # 1 m/s along x for 8.0 s: 80 steps of 0.1 m; goal at x = 8.3, so the robot is within 0.5 m at x = 7.9
    # (t = 7.9 s, not an instant): its path is the instants' 0 .. 7.6 m plus the last point, 7.9 m
    points = [(0.1 * k, 0.0) for k in range(81)]
    rec = _record(points)
    row = metrics.episode_metrics(_result(), rec, np.array([8.3, 0.0]), person_path_m=7.9 / 1.25, timeout_s=26.8)
    assert row["reached_05"] and row["time_to_goal_05_s"] == pytest.approx(7.9)
    assert row["robot_path_m"] == pytest.approx(7.9)
    assert row["path_ratio"] == pytest.approx(1.25) and not row["fb"]  # FB is strictly more than 1.25 x
    row = metrics.episode_metrics(_result(), rec, np.array([8.3, 0.0]), person_path_m=7.8 / 1.25, timeout_s=26.8)
    assert row["path_ratio"] == pytest.approx(7.9 / 7.8 * 1.25) and row["fb"]
    # at 0.3 m the robot never arrives (x = 8.0 is the last point): reached only at the authors' tolerance
    assert not row["reached_03"] and row["time_to_goal_03_s"] is None


def test_wiggles_between_instants_do_not_lengthen_the_paper_path() -> None:
    # straight at the instants, 0.3 m off to the side at every step in between: at 0.1 s steps the path is
    # much longer, at the 0.4 s instants it is the straight 1.2 m to the goal's neighbourhood
    points = [(0.1 * k, 0.0 if k % 4 == 0 else 0.3) for k in range(13)]
    rec = _record(points)
    row = metrics.episode_metrics(_result(), rec, np.array([1.6, 0.0]), person_path_m=1.0, timeout_s=26.8)
    assert row["time_to_goal_05_s"] == pytest.approx(1.2)
    assert row["robot_path_m"] == pytest.approx(1.2)


def test_max_fb_is_the_largest_ratio() -> None:
    rows = [{"path_ratio": 1.1}, {"path_ratio": 2.5}, {"path_ratio": None}, {"status": "cannot_start"}]
    assert metrics.max_fb(rows) == 2.5
    assert metrics.max_fb([{"path_ratio": None}]) is None


def test_collisions_at_instants_and_at_steps_are_separate() -> None:
    # a person passes 0.15 m from the robot at t = 0.5 s (between instants 0.4 and 0.8) only: the twin's
    # every-step check sees it, the paper's 0.4 s instants do not
    near = [5.0] * 20
    near[5] = 0.15
    near[8] = 0.25  # an instant: below 0.3 m but not 0.2 m
    rec = _record([(0.0, 0.0)] * 20, near)
    row = metrics.episode_metrics(
        _result(collision_021=True, collision_031=True, min_person_distance_m=0.15),
        rec,
        np.array([9.0, 0.0]),
        person_path_m=9.0,
        timeout_s=1.9,
    )
    assert row["coll21_steps"] and row["coll31_steps"] and row["min_dist_steps_m"] == 0.15
    assert not row["coll21_instants"] and row["coll31_instants"]
    assert row["first_coll31_instants_s"] == pytest.approx(0.8) and row["first_coll21_instants_s"] is None
    assert row["min_dist_instants_m"] == 0.25
    # not at the goal, no paper collision: a timeout; no success either way
    assert row["timeout"] and not row["success"] and not row["success_03"]


def test_a_collision_after_the_goal_does_not_count_for_the_paper() -> None:
    # within 0.5 m at t = 0.4 s; a person at 0.1 m at t = 0.8 s, before the twin's 0.3 m at t = 1.2 s
    # 0.1 m per step to x = 0.4, then 0.02 m per step; goal at x = 0.85
    points = [(x, 0.0) for x in (0.0, 0.1, 0.2, 0.3, 0.4, 0.42, 0.44, 0.46, 0.48, 0.5, 0.52, 0.54, 0.56)]
    near = [5.0] * 13
    near[8] = 0.1
    row = metrics.episode_metrics(
        _result(), _record(points, near), np.array([0.85, 0.0]), person_path_m=1.0, timeout_s=26.8
    )
    assert row["success"] and row["time_to_goal_05_s"] == pytest.approx(0.4)
    assert not row["coll21_instants"]
    assert row["reached_03"] and not row["success_03"]  # on the way to 0.3 m it collided at an instant
    assert row["time_to_goal_03_s"] == pytest.approx(1.2)
    assert not row["timeout"]


def test_a_start_beside_a_person_is_no_collision_but_the_next_instant_is() -> None:
    # the authors check after each 0.4 s step and evaluate from step 8 on: 0.17 m at the takeover (t = 0)
    # does not count; 0.17 m at t = 0.4 s, the first step's end, does
    near = [0.17] + [5.0] * 9
    row = metrics.episode_metrics(
        _result(), _record([(0.0, 0.0)] * 10, near), np.array([9.0, 0.0]), person_path_m=9.0, timeout_s=0.9
    )
    assert not row["coll21_instants"] and not row["coll31_instants"] and row["first_coll21_instants_s"] is None
    assert row["min_dist_instants_m"] == 5.0 and row["timeout"]  # t = 0.4 and 0.8 s only
    near[4] = 0.17
    row = metrics.episode_metrics(
        _result(), _record([(0.0, 0.0)] * 10, near), np.array([9.0, 0.0]), person_path_m=9.0, timeout_s=0.9
    )
    assert row["coll21_instants"] and row["first_coll21_instants_s"] == pytest.approx(0.4)
    assert not row["timeout"] and not row["success"]  # the authors count a collided timeout as neither


def test_an_episode_stopped_by_the_physics_is_no_timeout() -> None:
    row = metrics.episode_metrics(
        _result(termination="tipped_over"),
        _record([(0.0, 0.0)] * 5),
        np.array([9.0, 0.0]),
        person_path_m=9.0,
        timeout_s=26.8,
    )
    assert not row["timeout"] and not row["success"] and row["termination"] == "tipped_over"


def test_plan_time_percentiles() -> None:
    got = metrics.plan_times([4.0, 1.0, 3.0, 2.0])
    # numpy's linear interpolation: p50 between 2 and 3, p90 at 3 + 0.7 x (4 - 3)
    assert got == {
        "plan_ms_p50": 2.5,
        "plan_ms_p90": pytest.approx(3.7),
        "plan_ms_p99": pytest.approx(3.97),
        "plan_ms_mean": 2.5,
        "plan_ms_max": 4.0,
    }


# the roots of (k/n - p)^2 = z^2 p (1 - p) / n, z = 1.96, solved as a quadratic in p
@pytest.mark.parametrize(
    "k, n, low, high",
    [
        (0, 10, 0.0, 0.27753),  # 1.96^2 / (10 + 1.96^2) = 0.27753
        (5, 10, 0.23659, 0.76341),
        (10, 10, 0.72247, 1.0),
        (81, 100, 0.72221, 0.87485),
        (1, 4120, 0.0000428, 0.0013737),
    ],
)
def test_wilson_intervals_against_hand_computed_values(k: int, n: int, low: float, high: float) -> None:
    got = stats.wilson(k, n)
    assert got == pytest.approx((low, high), abs=5e-6)


def test_wilson_refuses_impossible_counts() -> None:
    for k, n in ((1, 0), (-1, 5), (6, 5), (True, 5)):
        with pytest.raises(ValueError):
            stats.wilson(k, n)


def test_the_summary_counts_rates_over_the_episodes_that_ran() -> None:
    from twin.bench import summary

    def row(status: str, **over) -> dict:
        base = {
            "file": "univ/test/students003.txt",
            "planner": "dwa",
            "params_sha256": "ab" * 32,
            "status": status,
            "path_ratio": 1.0,
            "time_to_goal_05_s": None,
            "plan_ms_p50": 2.0,
        }
        base.update({k: False for k in summary.RATES})
        base.update(over)
        return base

    rows = [
        row("ok", success=True, time_to_goal_05_s=20.0, pred_ade_m=0.2),
        row("ok", success=True, time_to_goal_05_s=22.0, pred_ade_m=0.4),
        row("ok", timeout=True, fb=True, path_ratio=1.6, pred_ade_m=None),
        row("ok", coll21_instants=True, coll31_instants=True, pred_ade_m=0.9),
        {"file": "univ/test/students003.txt", "planner": "dwa", "params_sha256": "ab" * 32, "status": "cannot_start"},
    ]
    (entry,) = summary.summarize(rows).values()
    assert (entry["episodes"], entry["ran"], entry["cannot_start"]) == (5, 4, 1)
    assert entry["success"]["k"] == 2 and entry["success"]["n"] == 4 and entry["success"]["rate"] == 0.5
    assert entry["success"]["ci95"] == pytest.approx(stats.wilson(2, 4))
    assert entry["timeout"]["rate"] == 0.25 and entry["coll21_instants"]["rate"] == 0.25
    assert entry["max_fb"] == 1.6 and entry["time_to_goal_s_median"] == 21.0 and entry["plan_ms_median"] == 2.0
    # forecast errors: over the episodes that have one (0.2, 0.4, 0.9), and apart for those that collided
    assert entry["pred_ade_m"] == pytest.approx(0.5) and entry["pred_ade_m_collided"] == pytest.approx(0.9)
    assert entry["pred_ade_m_not_collided"] == pytest.approx(0.3) and entry["pred_fde_m"] is None


def _forecast_record() -> metrics.Recorder:
    """21 steps of 0.1 s; person 7 walks x = 0.5 t and leaves the stage at t = 1.5 s, person 3 stands at (1, 1)."""
    rec = _record([(0.0, 0.0)] * 21)
    rec.people_ids = np.array([3, 7])
    for k in range(21):
        walker = [0.05 * k, 0.0] if k < 15 else [np.nan, np.nan]
        rec.people_xy.append(np.array([[1.0, 1.0], walker]))
    # at t = 0, for 0.4 s and 0.8 s ahead: person 7 0.3 m and 0.4 m off (truth x = 0.2, 0.4), person 3 exact
    rec.forecasts.append((0, np.array([7, 3]), np.array([[[0.5, 0.0], [0.4, 0.4]], [[1.0, 1.0], [1.0, 1.0]]]), 0.4))
    # at t = 1.0: person 7 is off stage at 1.8 s (not scored), person 3 exact
    rec.forecasts.append((10, np.array([7, 3]), np.array([[[9.0, 9.0]] * 2, [[1.0, 1.0]] * 2]), 0.4))
    # at t = 1.5: the horizon ends at 2.3 s, after the episode (not scored)
    rec.forecasts.append((15, np.array([3]), np.array([[[5.0, 5.0]] * 2]), 0.4))
    return rec


def test_forecast_errors_score_whole_horizons_of_people_on_stage() -> None:
    got = metrics.forecast_errors(_forecast_record())
    # three (step, person) forecasts: ADE (0.35 + 0 + 0) / 3, FDE (0.4 + 0 + 0) / 3
    assert got["pred_count"] == 3
    assert got["pred_ade_m"] == pytest.approx(0.35 / 3, abs=1e-12)
    assert got["pred_fde_m"] == pytest.approx(0.4 / 3, abs=1e-12)


def test_forecast_errors_without_forecasts_or_off_the_control_grid() -> None:
    assert metrics.forecast_errors(_record([(0.0, 0.0)] * 5)) == {
        "pred_ade_m": None,
        "pred_fde_m": None,
        "pred_count": 0,
    }
    rec = _forecast_record()
    # a forecast step of 0.25 s falls between the 0.1 s control steps: left out, the others still scored
    rec.forecasts.append((0, np.array([3]), np.ones((1, 2, 2)), 0.25))
    assert metrics.forecast_errors(rec) == metrics.forecast_errors(_forecast_record())
    rec.forecasts = rec.forecasts[-1:]
    assert metrics.forecast_errors(rec) == {"pred_ade_m": None, "pred_fde_m": None, "pred_count": 0}


def test_a_constant_velocity_forecast_of_a_straight_walker_is_exact(tmp_path) -> None:
    # In a real episode: mppi's constant-velocity people against the replay of a person walking
    # straight at 1 m/s (0.4 m per 0.4 s step), forecast 4.8 s ahead at every control step. The
    # episode starts one step into the track: at its first sample a tracker has no velocity yet.
    from tests.helpers import write_people, write_scenario
    from twin import scenario
    from twin.episode import Episode

    write_people(tmp_path, [(10 * k, 5, 1.0 + 0.4 * k, 2.0) for k in range(30)])
    path = write_scenario(
        tmp_path,
        """\
        version: 1
        name: straight
        timeout_s: 6.0
        goal: {x: 4.0, y: 0.0}
        people: {file: people.txt, tangible: false, start_s: 0.4}
        planner: {name: mppi, params: {samples: 32}}
        """,
    )
    sc, p = scenario.load(path)
    rec = metrics.Recorder()
    Episode.build(sc, p, None).run(step_observers=(rec,))
    got = metrics.forecast_errors(rec)
    # the forecasts made in the first 6 - 4.8 = 1.2 s have their horizon inside the episode
    assert got["pred_count"] >= 10
    assert got["pred_ade_m"] < 1e-5 and got["pred_fde_m"] < 1e-5  # float32 plans


def test_a_robot_knocked_over_is_its_own_column() -> None:
    rec = _record([(0.1 * k, 0.0) for k in range(10)], [1.0] * 10)
    tipped = metrics.episode_metrics(_result(termination="tipped_over"), rec, np.array([8.0, 0.0]), 8.0, 26.8)
    upright = metrics.episode_metrics(_result(), rec, np.array([8.0, 0.0]), 8.0, 26.8)
    assert tipped["tipped_over"] and not tipped["timeout"] and not upright["tipped_over"]


def test_a_column_added_later_is_rated_over_the_rows_that_have_it() -> None:
    from twin.bench import summary

    base = {"file": "univ/test/students001.txt", "planner": "mppi", "params_sha256": "0" * 64, "status": "ok"}
    base.update({k: False for k in summary.RATES if k != "tipped_over"})
    base.update(path_ratio=1.0, time_to_goal_05_s=None, plan_ms_p50=1.0)
    rows = [dict(base), dict(base, tipped_over=True), dict(base, tipped_over=False)]
    (entry,) = summary.summarize(rows).values()
    assert (entry["tipped_over"]["k"], entry["tipped_over"]["n"]) == (1, 2) and entry["success"]["n"] == 3


def test_obstacle_contact_is_a_column_and_a_rate_of_the_scenes_split() -> None:
    from twin.bench import summary

    row = metrics.episode_metrics(
        _result(obstacle_contact=True), _record([(0.0, 0.0), (0.1, 0.0)]), np.ones(2), 1.0, 0.1
    )
    assert row["obstacle_contact"] is True

    def scenes_row(touched: bool | None) -> dict:
        r = {"split": "scenes", "file": "eth/test/biwi_eth.txt", "planner": "mppi", "params_sha256": "cd" * 32}
        r.update({k: False for k in summary.RATES}, status="ok", path_ratio=1.0, time_to_goal_05_s=None)
        if touched is not None:
            r["obstacle_contact"] = touched
        return r

    (entry,) = summary.summarize([scenes_row(True), scenes_row(False), scenes_row(False), scenes_row(True)]).values()
    assert entry["obstacle_contact"]["rate"] == 0.5
    assert "touched an obstacle 50.0 [" in summary.lines(summary.summarize([scenes_row(True), scenes_row(False)]))[0]
    from twin.bench import report

    table = report.markdown(summary.summarize([scenes_row(True), scenes_row(False)]), compare=False)
    assert "| Touched obstacle | episodes |" in table and table.startswith("# Bench")
    assert table.splitlines()[-1].split(" | ")[-2].startswith("50.0 [")
    # rows written before the column: no rate, and the line says nothing of it
    old = summary.summarize([scenes_row(None)])
    assert next(iter(old.values()))["obstacle_contact"]["rate"] is None
    assert "obstacle" not in summary.lines(old)[0]
