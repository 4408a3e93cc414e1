"""planner.api: the registry, RobotLimits validation, and the Observation frame helpers."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner import registry
from planner.api import Command, Observation, PlanInfo, Planner, PlannerContext, RobotLimits
from planner.registry import make, names
from tests.helpers import require_learned_weights

CONTEXT = PlannerContext(limits=RobotLimits(), control_period_s=0.1)


def observation(pose=(0.0, 0.0, 0.0), ranges=(), angles=(), origin=(0.0, 0.0)) -> Observation:
    return Observation(
        t_s=0.0,
        pose_world=np.array(pose, dtype=float),
        velocity=np.zeros(2),
        goal_world=np.array([5.0, 0.0]),
        scan_ranges_m=np.array(ranges, dtype=float),
        scan_angles_rad=np.array(angles, dtype=float),
        scan_origin_robot=np.array(origin, dtype=float),
        scan_range_min_m=0.15,
        scan_range_max_m=12.0,
        people_ids=np.zeros(0, dtype=np.int64),
        people_xy_world=np.zeros((0, 8, 2)),
        people_vel_world=np.zeros((0, 8, 2)),
        people_valid=np.zeros((0, 8), dtype=bool),
        history_dt_s=0.4,
        person_radius_m=0.2,
        robot_radius_m=0.178,
    )


# ---- registry ----


def test_dwa_is_registered_and_builds():
    assert "dwa" in names()
    assert names() == sorted(names())
    planner = make("dwa", CONTEXT)
    assert isinstance(planner, Planner)
    assert planner.name == "dwa"


def test_unknown_planner_lists_the_valid_ones():
    with pytest.raises(KeyError) as excinfo:
        make("no-such-planner", CONTEXT)
    message = str(excinfo.value)
    assert "no-such-planner" in message
    for name in names():
        assert name in message


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError) as excinfo:
        make("dwa", CONTEXT, n_v=5, horizon_sec=2.0)
    message = str(excinfo.value)
    assert "horizon_sec" in message  # the offending name
    assert "horizon_s" in message  # and the valid ones, so the fix is obvious


def test_bad_parameter_value_is_a_clear_error():
    with pytest.raises(ValueError, match="n_v must be >= 1"):
        make("dwa", CONTEXT, n_v=0)
    with pytest.raises(ValueError, match="horizon_s must be finite"):
        make("dwa", CONTEXT, horizon_s=math.inf)


def test_registering_a_name_twice_is_refused():
    with pytest.raises(ValueError, match="registered twice"):
        registry.register("dwa")(lambda context, **params: None)


# ---- RobotLimits ----


def test_robot_limit_defaults_are_the_papers():
    limits = RobotLimits()
    assert (limits.v_min_mps, limits.v_max_mps, limits.w_max_radps) == (0.0, 0.7, 1.0)
    assert (limits.a_max_mps2, limits.alpha_max_radps2) == (0.5, 3.2)


@pytest.mark.parametrize("field", ["v_min_mps", "v_max_mps", "w_max_radps", "a_max_mps2", "alpha_max_radps2"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_robot_limits_reject_non_finite(field, value):
    with pytest.raises(ValueError, match=f"RobotLimits.{field} must be finite"):
        RobotLimits(**{field: value})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"v_min_mps": 0.8}, r"need v_min_mps <= 0 < v_max_mps .*got 0.8 and 0.7"),
        ({"v_min_mps": 0.1}, r"the robot must be able to stop"),
        ({"v_max_mps": 0.0}, r"need v_min_mps <= 0 < v_max_mps"),
        ({"w_max_radps": -1.0}, "w_max_radps must be > 0"),
        ({"a_max_mps2": 0.0}, "a_max_mps2 must be > 0"),
        ({"alpha_max_radps2": -3.2}, "alpha_max_radps2 must be > 0"),
    ],
)
def test_robot_limits_reject_inconsistent_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotLimits(**kwargs)


# ---- Observation frames ----


def test_to_robot_frame_by_hand():
    # Robot at (1, 2) facing +y (yaw pi/2). A world point at (1, 4) is 2 m straight ahead:
    # (2, 0). A world point at (0, 2) is 1 m to its left: (0, 1). (3, 2) is 2 m to its right.
    obs = observation(pose=(1.0, 2.0, math.pi / 2))
    np.testing.assert_allclose(obs.to_robot_frame(np.array([1.0, 4.0])), [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        obs.to_robot_frame(np.array([[0.0, 2.0], [3.0, 2.0]])), [[0.0, 1.0], [0.0, -2.0]], atol=1e-12
    )
    # Yaw 45 deg at the origin: the world point (1, 1) is sqrt(2) ahead; (1, 0) is at
    # (cos 45, -sin 45) = (0.7071, -0.7071).
    obs = observation(pose=(0.0, 0.0, math.pi / 4))
    np.testing.assert_allclose(
        obs.to_robot_frame(np.array([[1.0, 1.0], [1.0, 0.0]])),
        [[math.sqrt(2), 0.0], [math.sqrt(0.5), -math.sqrt(0.5)]],
        atol=1e-12,
    )
    # Batch shapes are kept: (H, T, 2) in, (H, T, 2) out.
    assert obs.to_robot_frame(np.zeros((3, 8, 2))).shape == (3, 8, 2)


def test_scan_points_drop_beams_without_return():
    # Beams at 0, 90 and 180 deg with ranges 2, inf, 1, starting at the lidar 0.1 m behind the
    # base: points (0.1 behind) + (2, 0) = (1.9, 0) and (-0.1 - 1, 0) = (-1.1, 0).
    obs = observation(ranges=(2.0, math.inf, 1.0), angles=(0.0, math.pi / 2, math.pi), origin=(-0.1, 0.0))
    np.testing.assert_allclose(obs.scan_points_robot(), [[1.9, 0.0], [-1.1, 0.0]], atol=1e-12)


def test_command_and_plan_info_defaults():
    cmd = Command(v_mps=0.1, w_radps=-0.2)
    assert (cmd.v_mps, cmd.w_radps) == (0.1, -0.2)
    info = PlanInfo()
    assert info.cost_terms == {} and info.plan_world is None and info.samples_world is None


# ---- the registry: api is a leaf, names resolve without side imports ----


def _fresh(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=str(Path(__file__).resolve().parents[2]),
    )
    return out.stdout.strip()


def test_api_imports_nothing_of_the_package():
    # a leaf: neither the registry nor any planner (nor torch) comes with it
    loaded = _fresh(
        "import sys, planner.api\nprint(sorted(m for m in sys.modules if m.startswith(('planner', 'torch'))))"
    )
    assert loaded == "['planner', 'planner.api']"


def test_a_planner_name_imports_only_its_own_module():
    # `dwa` is numpy only: building it must not pay for torch (2 s of a run's start-up)
    code = (
        "import sys\nfrom planner import registry\nregistry.PLANNERS.get('dwa')\n"
        "print(sorted(m for m in sys.modules if m.startswith(('planner.', 'torch')) and m.count('.') < 2))"
    )
    loaded = _fresh(code)
    assert "torch" not in loaded and "planner.mppi" not in loaded and "'planner.dwa'" in loaded
    # a preset imports its base planner's module and registers itself
    code = "import sys\nfrom planner import registry\nf = registry.PLANNERS.get('cem-niar')\n"
    assert _fresh(code + "print('planner.mppi' in sys.modules, f.__name__)") == "False factory"


def test_the_builtin_module_table_names_each_planners_module():
    from planner import builtin, registry

    registry.names()  # everything loaded
    for name, module in builtin.MODULES.items():
        factory = registry.PLANNERS.get(name)
        assert factory.__module__ == module, name
    own = {n for n in registry.names() if registry.PLANNERS.get(n).__module__ not in ("planner.builtin",)}
    assert own <= set(builtin.MODULES) | {n for n in own if n.startswith("test")}


def test_a_predictor_is_found_without_importing_the_planners_first():
    # the predictor registry loads its own modules; planner.builtin is not needed (nor imported)
    require_learned_weights()
    code = (
        "import sys\nfrom planner.registry import make_predictor\n"
        "print(make_predictor('nar', 0.4, 12).name, 'planner.builtin' in sys.modules)"
    )
    assert _fresh(code) == "nar False"
    assert _fresh("from planner import registry\nprint('mppi-nar' in registry.names())") == "True"


def test_a_preset_or_builtin_name_taken_by_someone_else_is_refused():
    # a factory registered under a built-in name before the built-ins load must not shadow them
    for name in ("mppi-niar", "dwa"):
        code = (
            "from planner import registry\n"
            f"registry.register({name!r})(lambda context, **p: None)\n"
            "try:\n"
            f"    registry.PLANNERS.get({name!r})\n"
            "except ValueError as e:\n"
            "    print(e)\n"
        )
        assert _fresh(code) == f"planner {name!r} is registered twice"
