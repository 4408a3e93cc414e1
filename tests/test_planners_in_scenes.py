"""Every registered planner runs in the twin (a real MuJoCo episode) in a scene with no people, one
person, and people who enter and leave the recording, and with observed histories of other lengths
than the learned models' 8 samples (issue 13, defect 1: the learned planners crashed at t = 0 when
nobody was tracked, and with `people.history_steps: 4`).

The names come from the registry, not from a hand list, so a planner registered later is swept too.
Sampling planners run with few samples here (the scenes, not the search, are under test); the
learned presets also run as shipped, in the scene with people entering and leaving.
"""

from __future__ import annotations

import pytest

from planner import registry
from planner.settings import POLICY_WEIGHTS
from tests.helpers import require_learned_weights, uses_learned_models, write_people, write_scenario
from twin import logread, recording, scenario
from twin.episode import Episode

TIMEOUT_S = 2.0
STEPS = 21  # t = 0, 0.1, ..., 2.0 s: 20 control periods plus the step at the timeout
FEW = {"samples": 32, "predictor_params": {"goal_samples": 2}}

# one person walking toward the robot's path from (3, 1.5) for 2 s (frames are 0.4 s apart, 10 per step)
ONE = [(10 * k, 1, 3.0 - 0.2 * k, 1.5 - 0.1 * k) for k in range(6)]
# person 2 leaves after 0.8 s, person 3 enters at 0.8 s, person 4 only at 1.2-1.6 s
COMINGS = sorted(
    [(10 * k, 2, 1.5 + 0.3 * k, -1.0) for k in range(3)]
    + [(10 * k, 3, 4.0 - 0.3 * k, 0.8) for k in range(2, 6)]
    + [(10 * k, 4, 2.0, 1.0 + 0.2 * k) for k in range(3, 5)]
)
SCENES = {"nobody": None, "one": ONE, "come_and_go": COMINGS}


def _params(name: str) -> dict:
    """Few samples and goal samples where the planner takes them (a sweep of scenes, not of search)."""
    params = {}
    if name.startswith(("mppi", "cem")):
        params["samples"] = FEW["samples"]
    if uses_learned_models(name):
        params["predictor_params"] = FEW["predictor_params"]
    if name == "policy":  # its presets name the shipped weights; the bare planner is given one of them
        params["weights"] = POLICY_WEIGHTS["td3"]
    return params


def _scenario(tmp_path, rows, planner: str, params: dict, people_extra: str = "") -> tuple:
    people = ""
    if rows is not None:
        write_people(tmp_path, rows)
        people = f"people: {{file: people.txt, tangible: false{people_extra}}}\n"
    path = write_scenario(
        tmp_path,
        f"""\
        version: 1
        name: sweep
        timeout_s: {TIMEOUT_S}
        goal: {{x: 4.0, y: 0.0}}
        """
        + people,
    )
    sc, p = scenario.load(path)
    return sc.model_copy(update={"planner": scenario.PlannerSpec(name=planner, params=params)}), p


def _run(tmp_path, rows, planner: str, params: dict, people_extra: str = "") -> dict:
    if uses_learned_models(planner):
        require_learned_weights()
    sc, p = _scenario(tmp_path, rows, planner, params, people_extra)
    return Episode.build(sc, p, None).run().metrics


def test_the_sweep_covers_every_registered_planner():
    names = registry.names()
    assert {"dwa", "mppi", "mppi-nar", "gcbc-niar"} <= set(names)
    assert len(names) >= 14


@pytest.mark.parametrize("scene", sorted(SCENES))
@pytest.mark.parametrize("planner", registry.names())
def test_every_planner_runs_in_every_scene(tmp_path, planner, scene):
    m = _run(tmp_path, SCENES[scene], planner, _params(planner))
    assert m["termination"] == "timeout" and m["steps"] == STEPS, m


@pytest.mark.parametrize("planner", [n for n in registry.names() if uses_learned_models(n)])
def test_the_learned_planners_run_as_shipped(tmp_path, planner):
    m = _run(tmp_path, COMINGS, planner, {})
    assert m["termination"] == "timeout" and m["steps"] == STEPS, m


@pytest.mark.parametrize("history_steps", [1, 4, 12])
@pytest.mark.parametrize("planner", ["mppi-nar", "mppi-niar", "gcbc-niar", "cem-hybrid"])
def test_learned_planners_take_other_history_lengths(tmp_path, planner, history_steps):
    # shorter histories are zero-padded as invalid, longer ones trimmed to the models' last 8 samples
    m = _run(tmp_path, COMINGS, planner, _params(planner), f", history_steps: {history_steps}")
    assert m["termination"] == "timeout" and m["steps"] == STEPS, m


def test_a_history_spacing_the_learned_models_cannot_use_is_a_parameter_error(tmp_path):
    # 0.5 s apart: the models saw 0.4 s; refused when the planner is built, at planner.params.predictor
    require_learned_weights()
    sc, p = _scenario(tmp_path, ONE, "mppi-nar", {}, ", history_dt_s: 0.5")
    with pytest.raises(scenario.FieldError, match="history_dt_s is 0.5") as e:
        Episode.build(sc, p, None)
    assert e.value.field == ("planner", "params", "predictor")
    sc, p = _scenario(tmp_path, ONE, "mppi", {"samples": 8}, ", history_dt_s: 0.5")
    Episode.build(sc, p, None)  # constant velocity takes any spacing


def test_dwa_stalled_before_a_wall_says_it_is_stuck(tmp_path):
    # issue 13, defect 11: DWA comes to rest in front of a 6 m wall across its way to the goal and
    # sends zero commands from then on; after stuck_after_s (1 s) of that its PlanInfo says so
    path = write_scenario(
        tmp_path,
        """\
        version: 1
        name: wall_stall
        timeout_s: 5.0
        goal: {x: 3.0, y: 0.0}
        obstacles:
          - {type: wall, points: [[1.5, -3.0], [1.5, 3.0]], thickness_m: 0.1, height_m: 1.0}
        planner: {name: dwa}
        """,
    )
    sc, p = scenario.load(path)
    steps = []
    ep = Episode.build(sc, p, None)
    rec = recording.Recorder(tmp_path / "run.mcap", ep)
    rec.finish(
        ep.run(
            step_observers=(
                rec,
                lambda v: steps.append(
                    (v.observation.t_s, v.observation.pose_world[0], v.observation.velocity, v.command, v.info)
                ),
            )
        )
    )
    resting = [
        abs(vel[0]) < 0.01 and abs(vel[1]) < 0.01 and abs(cmd.v_mps) < 0.01 and abs(cmd.w_radps) < 0.01
        for _, _, vel, cmd, _ in steps
    ]
    assert resting[-1], "the robot does not stall here: the scene no longer tests the report"
    since = next(i for i in range(len(steps)) if all(resting[i:]))  # the stall begins
    t0 = steps[since][0]
    assert 1.0 < t0 < 4.0
    for t, x, _, _, info in steps:
        expected = "stuck" if t >= t0 + 1.0 - 1e-9 else "ok"
        assert info.status == expected, (t, t0, info.status, info.reason)
        if expected == "stuck":
            assert info.reason.startswith(f"at rest {3.0 - x:.2f} m from the goal for {t - t0:.1f} s")
            assert info.diagnostics["stalled_s"] == pytest.approx(t - t0)
    assert steps[-1][1] < 1.45 - 0.178  # at rest in front of the wall, not at it
    # and the log says it too, step by step (the planner's DiagnosticStatus, at level WARN)
    logged = logread.read_log(tmp_path / "run.mcap").steps
    assert [s.planner_status for s in logged] == [
        info.status + (f": {info.reason}" if info.reason else "") for *_, info in steps
    ]
    assert logged[-1].planner_status.startswith("stuck: at rest")
