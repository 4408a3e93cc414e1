"""Goal-conditioned behaviour cloning (the paper's GCBC-NAR and GCBC-NIAR baselines), registered as `gcbc`.

The robot is one more agent of the learned human model (agent 0 of `planner.learned`), with the
planner's local goal as its goal; the people's goals come from ComputeHumanGoals. Every control
period the robot executes the model's most probable next action for itself, with no search:

1. people (the `max_people` nearest within `people_radius_m`), the sub-goal on the global plan and
   the local goal (distance clipped to [goal_min_m, goal_max_m]), exactly as `mppi` chooses them
   (the learned predictors move a final goal nearer than 3 m out along its ray, so the model does
   not slow down as an arriving person does; the robot brakes within `goal_tolerance_m`);
2. predictor.begin (encoders, goals), then the most likely joint path (`joint_mode`);
3. the robot agent's first predicted step, a displacement d over one model step (0.4 s), becomes
   the unicycle command that drives the arc from the robot's pose through d: in the robot frame,
   turning angle phi = 2 atan2(d_y, d_x), arc length s = |d| (phi / 2) / sin(phi / 2),
   (v, w) = (s, phi) / step_s; a displacement behind the robot (d_x <= 0) turns on the spot;
4. DynamicWindowClipping into the window reachable within one control period.

The predictor must offer `joint_mode(steps) -> (steps, 1 + H, 2)` (the learned `nar`, `niar`,
`hybrid`); constant velocity has no policy for the robot and is refused at construction.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from planner.api import Command, Observation, ParameterError, PlanInfo, PlannerContext
from planner.params import from_kwargs
from planner.predict import planning_predictor
from planner.progress import StallWatch
from planner.registry import register
from planner.sampling import DTYPE, LocalSceneBuilder, torch_threads
from planner.settings import GCBCParams, gcbc_needs_policy
from planner.torch_dynamics import TorchDynamics, arc_command


def displacement_to_command(d_robot: np.ndarray, step_s: float) -> tuple[float, float]:
    """(v_mps, w_radps) of the arc from the origin, heading +x, through `d_robot` (2,) in step_s
    (`torch_dynamics.arc_command`, in float64)."""
    v, w = arc_command(torch.as_tensor(np.asarray(d_robot, dtype=float)), step_s).tolist()
    return v, w


@register("gcbc")
class GCBCPlanner:
    """Executes the learned model's most probable action for the robot; fields of `GCBCParams`."""

    name = "gcbc"

    def __init__(self, context: PlannerContext, **params: Any) -> None:
        self.params: GCBCParams = from_kwargs(GCBCParams, params, self.name)
        p = self.params
        self.predictor = planning_predictor(
            p.predictor, p.step_s, p.horizon_steps, p.predictor_params, context.history_dt_s
        )
        if not callable(getattr(self.predictor, "joint_mode", None)):
            raise ParameterError(gcbc_needs_policy(self.name, p.predictor), ("predictor",))
        self.scenes = LocalSceneBuilder(self.name, p, self.predictor)
        self.stall = StallWatch(p.stuck_after_s)
        self.control = TorchDynamics(context.limits, float(context.control_period_s), "exact", DTYPE)

    def reset(self, seed: int) -> None:
        """A new episode: the generator (ComputeHumanGoals' samples) from `seed`, no global path."""
        self.scenes.reset(seed)
        self.stall.reset()

    def plan(self, obs: Observation) -> tuple[Command, PlanInfo]:
        """The model's most probable robot step as a window-clipped command. Does not modify `obs`."""
        with torch_threads(self.params.threads):
            return self._plan(obs)

    def _plan(self, obs: Observation) -> tuple[Command, PlanInfo]:
        p = self.params
        pose = np.asarray(obs.pose_world, dtype=float)
        velocity = torch.as_tensor(np.asarray(obs.velocity, dtype=float), dtype=DTYPE)
        goal_distance = float(np.hypot(*(np.asarray(obs.goal_world, dtype=float) - pose[:2])))
        if goal_distance <= p.goal_tolerance_m:
            cmd = self.control.clip(torch.zeros(2, dtype=DTYPE), velocity)
            return Command(float(cmd[0]), float(cmd[1])), PlanInfo(
                diagnostics={"arrived": 1.0, "goal_distance_m": goal_distance}
            )
        local = self.scenes.prepare(obs, pose, float(velocity[0]))
        index, local_goal = local.index, local.local_goal_xy
        joint = self.predictor.joint_mode(p.horizon_steps).numpy().astype(float)  # (T, 1 + H, 2)
        robot = joint[:, 0]
        d_robot = obs.to_robot_frame(robot[0])  # the first step, robot frame
        request = displacement_to_command(d_robot, p.step_s)
        cmd = self.control.clip(torch.tensor(request, dtype=DTYPE), velocity)
        path = np.concatenate([pose[None, :2], robot], axis=0)
        step = np.diff(path, axis=0)
        yaw = np.arctan2(step[:, 1], step[:, 0])
        info = PlanInfo(
            cost_terms={"total": 0.0},
            plan_world=np.concatenate([robot, yaw[:, None]], axis=1),
            predictions_world=joint[:, 1:].transpose(1, 0, 2).copy(),
            prediction_ids=np.asarray(obs.people_ids)[index].copy(),
            prediction_dt_s=float(p.step_s),
            diagnostics={
                "people": float(len(index)),
                "request_v_mps": request[0],
                "request_w_radps": request[1],
                "local_goal_x_m": float(local_goal[0]),
                "local_goal_y_m": float(local_goal[1]),
                "goal_distance_m": goal_distance,
            },
        )
        command = Command(float(cmd[0]), float(cmd[1]))
        self.stall.report(
            info,
            obs,
            command,
            goal_distance,
            p.goal_tolerance_m,
            lambda: f"the model's most likely robot step is to stay (requested {request})",
        )
        return command, info
