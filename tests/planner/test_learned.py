"""The learned predictors (`nar`, `niar`, `hybrid`) and the learned planners, without MuJoCo.

The behaviour checked here does not depend on what the weights learned, so these tests run on
freshly initialised models saved to a temporary folder: shapes at the boundary, best response
(a plan moves the people who see the robot and nobody else), finite likelihoods, exactness of
the NIAR flow density, ComputeHumanGoals, determinism, and every preset's command within the
robot's limits. GCBC's conversion from a predicted step to a command is checked with a stand-in
policy that walks straight to the goal; with the shipped weights, a slow test checks the real one.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from planner import learned
from planner.api import ParameterError
from planner.builtin import PRESETS, merge
from planner.gcbc import displacement_to_command
from planner.models.goals import compute_human_goals
from planner.models.nar import NAR, same_without
from planner.models.niar import NIAR, NIARConfig
from planner.predict import Prediction, build_scene, planning_predictor, select_people
from planner.registry import PREDICTORS, make, make_predictor
from tests.planner.toyworld import CONTEXT, LIMITS, StandInPredictor, Walker, drive, make_obs, wall_grid


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("weights")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        NAR().save(folder / "nar.pt")
        NIAR().save(folder / "niar.pt")
        NIAR(NIARConfig(velocity_input=True)).save(folder / "niar_v.pt")
    return {"nar": str(folder / "nar.pt"), "niar": str(folder / "niar.pt"), "niar_v": str(folder / "niar_v.pt")}


def predictor_params(name: str, weights: dict[str, str]) -> dict[str, Any]:
    if name == "niar":
        return {"weights": weights["niar"]}
    return {"weights": weights["nar"], "goal_weights": weights["niar"]}


def _scene(walkers, pose=(0.0, 0.0, 0.0), velocity=(0.3, 0.0), t_s=4.0, seed=0, index=None, static_map=None):
    obs = make_obs(pose, velocity, (8.0, 0.0), walkers=walkers, t_s=t_s, static_map=static_map)
    index = select_people(obs, 5, 5.0) if index is None else np.asarray(index)
    return build_scene(obs, index, np.array([5.0, 0.0]), 0.4, 12, torch.Generator().manual_seed(seed))


def _plans(k: int) -> torch.Tensor:
    """(K, 12, 3): straight lines along +x at speeds 0.05 .. 0.7 m/s."""
    v = torch.linspace(0.05, 0.7, k).view(k, 1)
    t = torch.arange(1, 13, dtype=torch.float32).view(1, 12) * 0.4
    return torch.stack([v * t, torch.zeros(k, 12), torch.zeros(k, 12)], dim=-1)


WALKERS = [Walker((2.0, 0.5), (-0.6, 0.0)), Walker((3.0, -1.0), (0.0, 0.4)), Walker((-1.5, 1.0), (0.5, 0.0))]


# ---- predictors at the boundary ----


@pytest.mark.parametrize("name", ["nar", "niar", "hybrid"])
@pytest.mark.parametrize("people", [3, 0])
def test_shapes_and_finite_likelihoods(name, people, weights):
    p = make_predictor(name, 0.4, 12, **predictor_params(name, weights))
    assert p.provides_log_likelihood and p.conditioned == (name == "nar")
    assert p.provides_unconditioned == (name == "nar")
    scene = _scene(WALKERS[:people])
    p.begin(scene)
    out = p.predict(scene, _plans(7))
    assert isinstance(out, Prediction)
    assert out.xy.shape == (7, 12, people, 2) and out.log_likelihood.shape == (7,)
    assert torch.isfinite(out.xy).all() and torch.isfinite(out.log_likelihood).all()
    if name == "nar":
        assert out.xy_unconditioned.shape == (12, people, 2) and torch.isfinite(out.xy_unconditioned).all()
    else:
        assert out.xy_unconditioned is None
        assert (out.xy == out.xy[:1]).all()  # one forecast for every plan
    assert p.goals.shape == (1 + people, 2)
    np.testing.assert_allclose(p.goals[0].numpy(), [5.0, 0.0])  # the robot's goal is its local goal
    assert p.joint_mode(12).shape == (12, 1 + people, 2)
    # the likelihood tells plans apart
    assert out.log_likelihood.unique().numel() > 1


def test_nar_best_response_moves_near_people_and_not_far_ones(weights):
    # person 0 is 1.5 m ahead of the robot, person 1 is 20 m away (nobody within 5 m of it):
    # the NAR's neighbours are fixed when the scene is encoded, the nearest within 5 m
    walkers = [Walker((1.5, 0.3), (-0.5, 0.0)), Walker((20.0, 5.0), (0.0, 0.5))]
    scene = _scene(walkers, index=[0, 1])
    p = make_predictor("nar", 0.4, 12, **predictor_params("nar", weights))
    p.begin(scene)
    plans = _plans(2)
    plans[1, :, 1] = torch.linspace(0.1, 1.2, 12)  # the second plan veers left toward the person
    out = p.predict(scene, plans)
    near = (out.xy[0, :, 0] - out.xy[1, :, 0]).norm(dim=-1)
    far = (out.xy[0, :, 1] - out.xy[1, :, 1]).norm(dim=-1)
    assert near.max() > 1e-3  # responds to the robot's plan
    assert far.max() == 0.0  # exactly unaffected
    # and the far person's forecast is its robot-free forecast
    torch.testing.assert_close(out.xy[0, :, 1], out.xy_unconditioned[:, 1])


CROWD = [Walker((1.0 + 0.6 * (i % 4), -0.9 + 0.6 * (i // 4)), (-0.3, 0.0)) for i in range(7)]


@pytest.mark.parametrize("walkers,index", [(WALKERS, None), (CROWD, list(range(7)))])
def test_nar_robot_free_forecast_is_the_people_rolled_out_alone(walkers, index, weights):
    # 3 people: the forecast is a column of the plans' rollout with the robot hidden; 7 people near
    # each other: the robot holds a neighbour slot that a person gets without it, so it is a
    # rollout of its own; both are the people's rollout encoded without the robot
    scene = _scene(walkers, index=index)
    p = make_predictor("nar", 0.4, 12, **predictor_params("nar", weights))
    p.begin(scene)
    hist, valid = learned.joint_history(scene)
    robot = torch.arange(hist.shape[0]) == 0
    assert same_without(p.model.encode_scene(hist, valid), robot) == (index is None)
    out = p.predict(scene, _plans(4))
    with torch.no_grad():
        alone, _ = p.model.rollout(p.model.encode_scene(hist[1:], valid[1:]), p.goals[1:], 1, 12)
    torch.testing.assert_close(out.xy_unconditioned, alone[0], atol=1e-5, rtol=0)
    assert (out.xy[0] - out.xy_unconditioned).abs().max() > 1e-4  # the robot does move them


@pytest.mark.parametrize("model", ["niar", "niar_v"])
def test_a_velocity_niar_reads_the_tracked_velocities_and_only_it(model, weights):
    scene = _scene(WALKERS, pose=(0.0, 0.0, 0.5), velocity=(0.4, 0.0))
    vel = learned.joint_velocity(scene)
    torch.testing.assert_close(vel[0], torch.tensor([0.4 * math.cos(0.5), 0.4 * math.sin(0.5)]))
    torch.testing.assert_close(vel[1:], scene.velocity)
    # the same histories, the people's velocities turned by 90 degrees
    turned = dataclasses.replace(scene, velocity=torch.stack([-scene.velocity[:, 1], scene.velocity[:, 0]], -1))
    forecasts = []
    for s in (scene, turned):
        p = make_predictor("niar", 0.4, 12, weights=weights[model])
        p.begin(s)
        forecasts.append(p.predict(s, _plans(3)).xy)
    assert torch.isfinite(forecasts[0]).all()
    # a NIAR of positions reads the histories only; one of velocities reads them too
    assert torch.equal(forecasts[0], forecasts[1]) == (model == "niar")
    # as the goal model of the NAR planner too
    p = make_predictor("nar", 0.4, 12, weights=weights["nar"], goal_weights=weights[model])
    p.begin(scene)
    assert torch.isfinite(p.predict(scene, _plans(3)).xy).all()


def test_hybrid_people_are_the_niar_forecast(weights):
    scene = _scene(WALKERS)
    hybrid = make_predictor("hybrid", 0.4, 12, **predictor_params("hybrid", weights))
    niar = make_predictor("niar", 0.4, 12, weights=weights["niar"])
    hybrid.begin(scene)
    niar.begin(_scene(WALKERS))  # the same seed: the same goals
    torch.testing.assert_close(hybrid.predict(scene, _plans(3)).xy, niar.predict(scene, _plans(3)).xy)


def test_niar_forecast_is_the_models_most_likely_sample(weights):
    scene = _scene(WALKERS)
    p = make_predictor("niar", 0.4, 12, weights=weights["niar"])
    p.begin(scene)
    hist, valid = learned.joint_history(scene)
    with torch.no_grad():
        xy, _ = p.niar.sample_scene(p.niar.encode_scene(hist, valid), p.goals, torch.zeros(1, 12, 4, 2))
    torch.testing.assert_close(p.joint_mode(12), xy[0])


@pytest.mark.parametrize("name", ["niar", "hybrid"])
def test_robot_paths_are_the_niar_samples_of_the_robot_agent(weights, name):
    # cem's latent space: the robot agent's row of NIAR.sample_scene for the same noise, the people's
    # noise at 0 (each agent's conditional depends only on its own noise); z = 0 is the mode path
    scene = _scene(WALKERS)
    p = make_predictor(name, 0.4, 12, **predictor_params(name, weights))
    p.begin(scene)
    z = torch.randn(5, 12, 2, generator=torch.Generator().manual_seed(3))
    hist, valid = learned.joint_history(scene)
    joint_z = torch.zeros(5, 12, 1 + scene.count, 2)
    joint_z[:, :, 0] = z
    with torch.no_grad():
        xy, _ = p.niar.sample_scene(p.niar.encode_scene(hist, valid), p.goals, joint_z)
    torch.testing.assert_close(p.robot_paths(z), xy[:, :, 0])
    torch.testing.assert_close(p.robot_paths(torch.zeros(1, 12, 2))[0], p.joint_mode(12)[:, 0])


def test_latent_cem_needs_a_predictor_with_robot_paths(weights):
    nar = predictor_params("nar", weights)
    with pytest.raises(ParameterError, match="robot_paths") as e:
        make("cem", CONTEXT, predictor="nar", predictor_params=nar, space="latent", samples=20)
    assert e.value.key == ("predictor",)
    from planner import settings

    with pytest.raises(ParameterError, match="use niar or hybrid"):
        settings.check("cem", {"predictor": "nar", "space": "latent"}, 0.4)
    with pytest.raises(ParameterError, match="space must be 'controls' or 'latent'"):
        make("cem", CONTEXT, space="z")


def test_niar_density_with_full_passes_is_the_exact_flow_density(weights):
    scene = _scene(WALKERS)
    exact = make_predictor("niar", 0.4, 12, weights=weights["niar"], likelihood_passes=12)
    exact.begin(scene)
    plans = _plans(4)
    ll = exact.predict(scene, plans).log_likelihood
    # reference: invert the plan's steps through the flow, one step at a time (planner.models.niar)
    steps = learned.plan_steps(scene.robot_state[:2], plans[..., :2]) @ exact._rot.T
    with torch.no_grad():
        _, lp = exact.niar.invert(exact._cond[:1].expand(4, -1), steps)
    torch.testing.assert_close(ll, lp.sum(dim=1), rtol=1e-4, atol=1e-3)
    one = make_predictor("niar", 0.4, 12, weights=weights["niar"])
    one.begin(_scene(WALKERS))
    assert not torch.allclose(one.predict(scene, plans).log_likelihood, ll)  # 1 pass is the approximation


def test_a_near_robot_goal_is_moved_out_along_its_ray(weights):
    # the final goal 1 m ahead-left of the robot at (1, 1): the model is given it 3 m away instead
    obs = make_obs((1.0, 1.0, 0.0), (0.3, 0.0), (1.6, 1.8), walkers=WALKERS, t_s=4.0)
    scene = build_scene(obs, select_people(obs, 5, 5.0), np.array([1.6, 1.8]), 0.4, 12, torch.Generator())
    p = make_predictor("niar", 0.4, 12, weights=weights["niar"])
    p.begin(scene)
    np.testing.assert_allclose(p.goals[0].numpy(), [1.0 + 1.8, 1.0 + 2.4], atol=1e-5)


def test_robot_history_is_its_pose_extrapolated_backwards():
    # at (1, 2) heading pi/2 at 0.5 m/s: 0.4 s ago at (1, 1.8), 2.8 s ago at (1, 0.6)
    scene = _scene(WALKERS, pose=(1.0, 2.0, math.pi / 2), velocity=(0.5, 0.0))
    hist, valid = learned.joint_history(scene)
    assert hist.shape == (4, 8, 2) and valid[0].all()
    np.testing.assert_allclose(hist[0, -2].numpy(), [1.0, 1.8], atol=1e-6)
    np.testing.assert_allclose(hist[0, 0].numpy(), [1.0, 0.6], atol=1e-6)
    torch.testing.assert_close(hist[1:], scene.history_xy)


def _with_robot_history(scene, xy, valid):
    obs = dataclasses.replace(
        scene.observation, robot_xy_history_world=np.asarray(xy, float), robot_history_valid=np.asarray(valid, bool)
    )
    return dataclasses.replace(scene, observation=obs)


def test_robot_history_is_the_observations_where_valid_and_extrapolated_elsewhere():
    # at (1, 2) heading pi/2 at 0.5 m/s; a history that wandered in x, its 3 oldest samples unknown
    scene = _scene(WALKERS, pose=(1.0, 2.0, math.pi / 2), velocity=(0.5, 0.0))
    given = np.array([[0.0, 0.0]] * 3 + [[0.1 * k, 0.2 * k] for k in range(5)])
    given[-1] = [1.0, 2.0]
    known = np.array([False] * 3 + [True] * 5)
    hist, valid = learned.joint_history(_with_robot_history(scene, given, known))
    assert valid[0].all()
    np.testing.assert_allclose(hist[0, 3:].numpy(), given[3:], atol=1e-6)  # the given history, as given
    # the unknown ones extrapolated: 2.8 s, 2.4 s, 2.0 s ago at 0.5 m/s along +y
    np.testing.assert_allclose(hist[0, :3].numpy(), [[1.0, 0.6], [1.0, 0.8], [1.0, 1.0]], atol=1e-6)
    torch.testing.assert_close(hist[1:], scene.history_xy)
    # a shorter history covers the newest samples only; a longer one keeps its last 8
    short, _ = learned.joint_history(_with_robot_history(scene, given[-2:], known[-2:]))
    np.testing.assert_allclose(short[0, -2:].numpy(), given[-2:], atol=1e-6)
    np.testing.assert_allclose(short[0, :-2].numpy(), learned.joint_history(scene)[0][0, :-2].numpy(), atol=1e-6)
    longer = np.concatenate([np.full((4, 2), 9.0), given])
    long, _ = learned.joint_history(_with_robot_history(scene, longer, np.r_[[True] * 4, known]))
    torch.testing.assert_close(long, hist)


@pytest.mark.parametrize("name", ["nar", "niar"])
def test_the_predictors_see_the_robots_given_history(name, weights):
    # the same scene with the robot's history given as a curve, not a straight line: the forecasts differ
    scene = _scene(WALKERS, pose=(1.0, 0.0, 0.0), velocity=(0.5, 0.0))
    curve = np.array([[1.0 - 0.2 * k, 0.3 * k * k / 49] for k in range(7, -1, -1)])
    bent = _with_robot_history(scene, curve, np.ones(8, bool))
    plans = _plans(4)
    forecasts = []
    for s in (scene, bent):
        p = make_predictor(name, 0.4, 12, **predictor_params(name, weights))
        p.begin(s)
        forecasts.append(p.predict(s, plans).xy)
    assert not torch.allclose(forecasts[0], forecasts[1], atol=1e-4)


def _with_history(scene, steps: int):
    """The scene with its people's history cut to the last `steps` samples (more: padded with
    copies of the oldest, as a longer track would have)."""
    xy, valid = scene.history_xy, scene.history_valid
    if steps <= xy.shape[1]:
        xy, valid = xy[:, -steps:], valid[:, -steps:]
    else:
        extra = steps - xy.shape[1]
        xy = torch.cat([xy[:, :1].expand(-1, extra, 2) + 1.0, xy], 1)  # older samples, anything
        valid = torch.cat([valid[:, :1].expand(-1, extra), valid], 1)
    return dataclasses.replace(scene, history_xy=xy, history_valid=valid)


@pytest.mark.parametrize("steps", [1, 4, 12])
def test_joint_history_pads_short_and_trims_long_histories(steps):
    # the models' 8 samples: 4 given -> the 4 oldest zero and invalid; 12 given -> the last 8 kept
    scene = _scene(WALKERS, t_s=4.0)  # seen since t = 0: all 8 samples valid
    full_hist, full_valid = learned.joint_history(scene)
    hist, valid = learned.joint_history(_with_history(scene, steps))
    assert hist.shape == full_hist.shape == (4, 8, 2)
    keep = min(steps, 8)
    torch.testing.assert_close(hist[:, -keep:], full_hist[:, -keep:])
    assert torch.equal(valid[1:, -keep:], full_valid[1:, -keep:]) and valid[0].all()
    assert not valid[1:, : 8 - keep].any() and (hist[1:, : 8 - keep] == 0).all()
    torch.testing.assert_close(hist[0], full_hist[0])  # the robot's own past does not depend on it


@pytest.mark.parametrize("name", ["nar", "niar", "hybrid"])
def test_a_history_spacing_the_models_were_not_trained_on_is_a_parameter_error(name, weights):
    params = predictor_params(name, weights)
    assert planning_predictor(name, 0.4, 12, params, 0.4).name == name
    assert planning_predictor(name, 0.4, 12, params, None).name == name  # not known: not checked
    with pytest.raises(ParameterError, match=r"needs the people's history 0.4 s apart.*history_dt_s is 0.5") as e:
        planning_predictor(name, 0.4, 12, params, 0.5)
    assert e.value.key == ("predictor",)
    assert planning_predictor("constant_velocity", 0.4, 12, {}, 0.5).history_dt_s is None  # any spacing


def test_human_goals_avoid_the_static_map(weights):
    niar = NIAR.load(weights["niar"])
    scene = _scene(WALKERS)
    hist, valid = learned.joint_history(scene)
    encoded = niar.encode_scene(hist, valid)
    free = compute_human_goals(niar, encoded, 64, torch.Generator().manual_seed(3))
    # a wall of occupied cells over each free goal: the optimised goal moves out of it
    grid = wall_grid(
        [((float(g[0]) - 0.3, float(g[1])), (float(g[0]) + 0.3, float(g[1]))) for g in free], thickness_m=0.6
    )
    reward = learned.static_map_reward(grid, 100.0)
    assert (reward(free.view(-1, 1, 1, 2)) == -100.0).all()  # (A, S = 1, T = 1, 2) -> (A, 1)
    walled = compute_human_goals(niar, encoded, 64, torch.Generator().manual_seed(3), reward)
    assert (reward(walled.view(-1, 1, 1, 2)) == 0).all()
    # and the predictor hands its static map to ComputeHumanGoals
    p = make_predictor("niar", 0.4, 12, weights=weights["niar"], goal_map_penalty=100.0)
    p.begin(_scene(WALKERS, seed=3, static_map=grid))
    assert (reward(p.goals[1:].view(-1, 1, 1, 2)) == 0).all()


def test_missing_weights_and_bad_parameters_are_clear(tmp_path, weights):
    missing = tmp_path / "nowhere" / "nar.pt"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        make_predictor("nar", 0.4, 12, weights=str(missing), goal_weights=weights["niar"])
    with pytest.raises(FileNotFoundError, match="goal_weights"):
        make_predictor("nar", 0.4, 12, weights=weights["nar"], goal_weights=str(missing))
    with pytest.raises(ParameterError, match="goal_sampels"):
        make_predictor("niar", 0.4, 12, weights=weights["niar"], goal_sampels=3)
    with pytest.raises(ParameterError, match="step_s must be 0.4"):
        make_predictor("niar", 0.25, 12, weights=weights["niar"])
    with pytest.raises(ParameterError, match="likelihood_passes"):
        make_predictor("niar", 0.4, 12, weights=weights["niar"], likelihood_passes=13)
    with pytest.raises(ParameterError, match="no policy for the robot"):
        make("gcbc", CONTEXT, predictor="constant_velocity")
    # a file that is not NAR weights: junk, or NIAR weights under the NAR's parameter
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"junk")
    with pytest.raises(ParameterError, match=f"predictor parameter weights: {junk}: not a readable"):
        make_predictor("nar", 0.4, 12, weights=str(junk), goal_weights=weights["niar"])
    with pytest.raises(ParameterError, match="predictor parameter weights: .*holds a 'niar' model, expected 'nar'"):
        make_predictor("nar", 0.4, 12, weights=weights["niar"], goal_weights=weights["niar"])


def test_default_weights_live_in_planner_weights():
    assert learned.default_weights("nar") == Path(learned.__file__).parent / "weights" / "nar.pt"


# ---- planners ----


def test_presets_merge_the_scenarios_parameters_over_theirs():
    preset = {"predictor": "nar", "critics": {"imitation": {"enabled": True}, "social": {"enabled": True}}}
    given = {"critics": {"social": {"weight": 2.0}}, "samples": 10}
    assert merge(preset, given) == {
        "predictor": "nar",
        "samples": 10,
        "critics": {"imitation": {"enabled": True}, "social": {"enabled": True, "weight": 2.0}},
    }
    assert preset["critics"]["social"] == {"enabled": True}  # not modified


LEARNED_PRESETS = sorted(n for n, (_, p) in PRESETS.items() if "predictor" in p)  # all but mppi-tuned


def _preset_params(name: str, weights: dict[str, str]) -> dict[str, Any]:
    preset = PRESETS[name][1]
    params: dict[str, Any] = {"predictor_params": predictor_params(preset["predictor"], weights)}
    if preset.get("predictor_params", {}).get("weights", "").endswith("niar_v.pt"):  # the velocity NIAR's kind
        params["predictor_params"]["weights"] = weights["niar_v"]
    if name.startswith(("mppi", "cem")):
        params["samples"] = 48
    return params


def test_the_presets_without_a_learned_predictor_are_the_tuned_mppi_and_the_rl_policies():
    assert sorted(set(PRESETS) - set(LEARNED_PRESETS)) == ["cql", "mppi-tuned", "td3", "td3-bc"]


@pytest.mark.parametrize("name", LEARNED_PRESETS)
def test_every_learned_planner_commands_within_the_limits(name, weights):
    run = drive(
        name,
        (6.0, 0.0),
        walkers=WALKERS,
        steps=4,
        velocity=(0.3, 0.2),
        keep_infos=True,
        **_preset_params(name, weights),
    )
    v, w = run.commands[:, 0], run.commands[:, 1]
    assert ((v >= LIMITS.v_min_mps - 1e-6) & (v <= LIMITS.v_max_mps + 1e-6)).all()
    assert (np.abs(w) <= LIMITS.w_max_radps + 1e-6).all()
    previous = np.vstack([[0.3, 0.2], run.commands[:-1]])
    dv, dw = np.abs(run.commands - previous).T
    assert (dv <= LIMITS.a_max_mps2 * 0.1 + 1e-5).all() and (dw <= LIMITS.alpha_max_radps2 * 0.1 + 1e-5).all()
    info = run.infos[-1]
    assert math.isfinite(info.cost_terms["total"])
    assert info.predictions_world.shape[0] == len(info.prediction_ids) == 3
    planner = make(name, CONTEXT, **_preset_params(name, weights))
    assert planner.name == name
    if name.startswith(("mppi", "cem")):
        terms = set(info.cost_terms)
        critics = PRESETS[name][1]["critics"]
        social = critics.get("social", {}).get("enabled", False)  # the NAR presets, but -nsi
        imitation = critics.get("imitation", {}).get("enabled", True)  # all but mppi-niar-tuned
        assert ("imitation" in terms) == imitation and ("social" in terms) == social


@pytest.mark.parametrize("name", ["mppi-nar", "mppi-niar", "cem-hybrid", "cem-hybrid-l", "gcbc-nar"])
def test_learned_planners_are_deterministic_for_a_seed(name, weights):
    def run(seed: int) -> np.ndarray:
        # poses and the last plan: the first commands may all sit at the window's edges, seed or not
        r = drive(
            name, (6.0, 0.0), walkers=WALKERS, steps=3, seed=seed, keep_infos=True, **_preset_params(name, weights)
        )
        return np.concatenate([r.poses, r.infos[-1].plan_world])

    first = run(4)
    np.testing.assert_array_equal(first, run(4))
    if not name.startswith("gcbc"):  # gcbc's only randomness is in the goal samples
        assert not np.array_equal(first, run(5))


def test_a_preset_refuses_a_predictor_without_its_critics(weights):
    with pytest.raises(ParameterError, match="imitation: needs a predictor with log_likelihood"):
        make("mppi-nar", CONTEXT, predictor="constant_velocity")


def test_displacement_to_command_by_hand():
    assert displacement_to_command(np.array([0.28, 0.0]), 0.4) == pytest.approx((0.7, 0.0))
    # a quarter circle of radius 1: arc length pi/2, turn pi/2
    assert displacement_to_command(np.array([1.0, 1.0]), 0.4) == pytest.approx((math.pi / 2 / 0.4, math.pi / 2 / 0.4))
    v, w = displacement_to_command(np.array([-0.1, -0.1]), 0.4)
    assert v == 0.0 and w < 0  # behind, to the right: turn right on the spot
    assert displacement_to_command(np.zeros(2), 0.4) == (0.0, 0.0)


class StraightToGoal(StandInPredictor):
    """A stand-in policy: the robot agent walks 0.5 m per step straight to its goal; people stand."""

    name = "test-straight-to-goal"

    def begin(self, scene) -> None:
        start = scene.robot_state[:2]
        direction = (scene.robot_goal - start) / (scene.robot_goal - start).norm()
        robot = start + direction * 0.5 * torch.arange(1, self.horizon + 1).view(-1, 1)
        people = scene.position.expand(self.horizon, -1, -1)
        self._joint = torch.cat([robot.unsqueeze(1), people], dim=1)

    def predict(self, scene, robot_plans):
        return Prediction(xy=self._joint[:, 1:].unsqueeze(0).expand(robot_plans.shape[0], -1, -1, -1))

    def joint_mode(self, steps: int) -> torch.Tensor:
        return self._joint[:steps]


def test_gcbc_heads_to_its_goal_in_free_space():
    # goal 4 m to the left of a robot facing +x: it turns toward it and drives there
    with PREDICTORS.registered("test-straight-to-goal", StraightToGoal):
        run = drive("gcbc", (0.0, 4.0), steps=150, stop_within=0.3, predictor="test-straight-to-goal")
    assert np.hypot(*(run.poses[-1, :2] - [0.0, 4.0])) <= 0.3
    assert len(run.commands) < 150


@pytest.mark.slow
@pytest.mark.parametrize("name", ["gcbc-nar", "gcbc-niar"])
def test_gcbc_with_the_shipped_weights_heads_to_its_goal(name):
    if not (learned.default_weights("nar").is_file() and learned.default_weights("niar").is_file()):
        pytest.skip("planner/weights/nar.pt and niar.pt are not there yet")
    run = drive(name, (6.0, 0.0), steps=120)
    distances = np.hypot(*(run.poses[:, :2] - [6.0, 0.0]).T)
    assert distances[-1] < distances[0] - 3.0


# ---- stochastic forecasts (the "-ST" presets) ----


@pytest.mark.parametrize("name", ["nar", "niar", "hybrid"])
def test_stochastic_forecasts_are_seeded_draws_with_the_robots_likelihood_unchanged(name, weights):
    def run(stochastic: bool, seed: int):
        p = make_predictor(name, 0.4, 12, **predictor_params(name, weights), stochastic=stochastic)
        scene = _scene(WALKERS, seed=seed)
        p.begin(scene)
        return p.predict(scene, _plans(5))

    mode, drawn, again, other = run(False, 0), run(True, 0), run(True, 0), run(True, 1)
    assert torch.equal(drawn.xy, again.xy) and torch.equal(drawn.log_likelihood, again.log_likelihood)
    assert not torch.allclose(drawn.xy, mode.xy, atol=1e-3) and not torch.allclose(drawn.xy, other.xy, atol=1e-3)
    # the people's first step is drawn too: a random forecast, not the mode shifted later
    assert (drawn.xy[:, 0] - mode.xy[:, 0]).norm(dim=-1).max() > 1e-4
    if name == "nar":
        # each plan's people respond with a draw of their own
        assert not torch.allclose(drawn.xy[0], drawn.xy[1], atol=1e-3)
    else:
        # one draw per planning step, shared by the plans
        assert (drawn.xy == drawn.xy[:1]).all()
    if name == "niar":
        # the goals and the robot agent's row (z = 0) are those of the most likely forecast, so phi3 is
        # exactly the deterministic one's (hybrid's phi3 is the NAR's among the drawn people: it changes)
        torch.testing.assert_close(drawn.log_likelihood, mode.log_likelihood, rtol=0, atol=0)


@pytest.mark.parametrize("name", ["niar", "hybrid"])
def test_people_who_do_not_see_the_robot_are_forecast_alike_wherever_it_is(name, weights):
    def forecast(pose, see: bool):
        p = make_predictor(name, 0.4, 12, **predictor_params(name, weights), people_see_robot=see)
        scene = _scene(WALKERS, pose=pose, index=[0, 1, 2])
        p.begin(scene)
        return p.predict(scene, _plans(3))

    here, there = (0.0, 0.0, 0.0), (1.5, 0.4, 0.3)  # the robot 1.5 m on, beside person 0
    blind_here, blind_there = forecast(here, False), forecast(there, False)
    assert torch.equal(blind_here.xy, blind_there.xy)  # exactly: the people are encoded without it
    seen_here, seen_there = forecast(here, True), forecast(there, True)
    assert not torch.allclose(seen_here.xy, seen_there.xy, atol=1e-4)  # the robot is one of their neighbours
    if name == "niar":
        # the robot agent's own context sees the people either way: phi3 is the same
        torch.testing.assert_close(blind_here.log_likelihood, seen_here.log_likelihood, rtol=0, atol=0)


@pytest.mark.parametrize("walkers,index", [(WALKERS, None), (CROWD, list(range(7)))])
def test_stochastic_nar_keeps_the_most_likely_robot_free_baseline(walkers, index, weights):
    # phi4's baseline is the people's most likely path without the robot, whether it comes from the
    # plans' rollout (3 people) or from a rollout of its own (7 people close together)
    def unconditioned(stochastic: bool) -> torch.Tensor:
        p = make_predictor("nar", 0.4, 12, **predictor_params("nar", weights), stochastic=stochastic)
        scene = _scene(walkers, index=index)
        p.begin(scene)
        return p.predict(scene, _plans(4)).xy_unconditioned

    torch.testing.assert_close(unconditioned(True), unconditioned(False), rtol=0, atol=1e-5)
