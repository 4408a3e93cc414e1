"""DWA with predicted people (the paper's DWA-NAR baseline), registered as `dwa-pred`.

Plain `dwa` takes people as static circles where they stand now. Here they are where the predictor
says they will be when the robot gets there:

- static obstacles are the lidar returns minus those of the planned people (the `max_people`
  nearest within `people_radius_m`; other people stay static obstacles, as in `mppi`);
- each sample (v, w), held for `horizon_steps` steps of `step_s` (the predictor's grid, 12 x 0.4 s
  as in the paper's prediction horizon), is rolled out in the world frame and handed to the
  predictor (a plan-conditioned predictor such as NAR gives each sample its own best response);
- DWA's collision check along each sample's curvature (Fox et al.'s dist, `clearance_cap_m` of
  path) then also tests the people: the path point at arc length s is reached at time s / v, and
  the people are placed where they are predicted at that time (linearly interpolated between
  predicted steps, held at the last prediction beyond the horizon). The free length, the
  admissibility (can brake before the first collision) and the clearance term are DWA's.

So a standing person is exactly plain DWA's obstacle, and a walker is avoided where it will be.
Time-based costs over the horizon (time spent close to a person) are not used: they make slowing
down the cheapest way to postpone a predicted collision beyond the horizon, so the robot would
creep toward a standing person until it froze.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from planner.api import Observation, PlanInfo, PlannerContext
from planner.dwa import DWAPlanner
from planner.dynamics import transform_poses, unicycle_rollout
from planner.predict import build_scene, clip_goal, planning_predictor, select_people
from planner.registry import register
from planner.sampling import torch_threads
from planner.settings import DWAPredParams

DTYPE = torch.float32


@register("dwa-pred")
class DWAPredPlanner(DWAPlanner):
    """DWA over predicted people; parameters are the fields of `DWAPredParams`."""

    name = "dwa-pred"
    params_class = DWAPredParams

    def __init__(self, context: PlannerContext, **params: Any) -> None:
        super().__init__(context, **params)
        p: DWAPredParams = self.params  # type: ignore[assignment]
        self.predictor = planning_predictor(
            p.predictor, p.step_s, p.horizon_steps, p.predictor_params, context.history_dt_s
        )
        self._generator = torch.Generator()
        self._index = np.zeros(0, dtype=np.int64)
        self._prediction: np.ndarray | None = None  # (K, T, H, 2) world
        self._ids = np.zeros(0, dtype=np.int64)

    def reset(self, seed: int) -> None:
        """Start an episode: the predictor's generator from `seed`."""
        super().reset(seed)
        self._generator.manual_seed(int(seed) % (2**63))

    def _static_obstacles(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """Lidar points without the planned people's returns; no people as static circles."""
        p: DWAPredParams = self.params  # type: ignore[assignment]
        self._index = select_people(obs, p.max_people, p.people_radius_m)
        self._ids = np.asarray(obs.people_ids)[self._index]
        self._prediction = None
        points = obs.scan_points_robot()
        if len(self._index) and len(points):
            people = obs.to_robot_frame(np.asarray(obs.people_xy_world, dtype=float)[self._index, -1])
            d2 = ((points[:, None, :] - people[None]) ** 2).sum(-1)
            r = obs.person_radius_m + p.people_clearance_m
            points = points[(d2 > r * r).all(axis=1)]
        return points, np.zeros((0, 2))

    def _people_clearance(
        self, obs: Observation, samples: np.ndarray, paths: np.ndarray
    ) -> tuple[np.ndarray, float] | None:
        p: DWAPredParams = self.params  # type: ignore[assignment]
        if len(self._index) == 0:
            return None
        k, n_path = paths.shape[:2]
        pose = np.asarray(obs.pose_world, dtype=float)
        t_len = p.horizon_steps
        held = np.broadcast_to(samples[:, None, :], (k, t_len, 2))
        plans = unicycle_rollout(pose, held, p.step_s)  # (K, T, 3) world, at the predictor's steps
        goal = clip_goal(pose[:2], np.asarray(obs.goal_world, dtype=float), p.goal_min_m, p.goal_max_m)
        with torch_threads(p.threads):
            scene = build_scene(obs, self._index, goal, p.step_s, t_len, self._generator, DTYPE)
            self.predictor.begin(scene)
            xy = self.predictor.predict(scene, torch.as_tensor(plans, dtype=DTYPE)).xy
            if tuple(xy.shape) != (k, t_len, len(self._index), 2):
                raise ValueError(
                    f"dwa-pred: predictor {self.predictor.name!r} returned xy of shape "
                    f"{tuple(xy.shape)}, expected ({k}, {t_len}, {len(self._index)}, 2)"
                )
            predicted = xy.numpy().astype(float)
        self._prediction = predicted
        now = np.asarray(obs.people_xy_world, dtype=float)[self._index, -1]  # (H, 2)
        # people at times 0, step, ..., T * step: (K, T + 1, H, 2)
        track = np.concatenate([np.broadcast_to(now, (k, 1, *now.shape)), predicted], axis=1)
        # time at which each path point is reached: arc length / v (v = 0: the path is the start)
        speed = np.abs(samples[:, 0])
        arc = (np.arange(1, n_path + 1) * (p.clearance_cap_m / n_path))[None, :]  # (1, P)
        with np.errstate(divide="ignore"):
            t = np.where(speed[:, None] > 1e-9, arc / speed[:, None], 0.0)  # (K, P)
        f = np.clip(t / p.step_s, 0.0, float(t_len))
        lo = np.minimum(np.floor(f).astype(np.int64), t_len - 1)
        frac = (f - lo)[..., None, None]  # (K, P, 1, 1)
        rows = np.arange(k)[:, None]
        people = track[rows, lo] * (1.0 - frac) + track[rows, lo + 1] * frac  # (K, P, H, 2) world
        path_world = transform_poses(paths, pose)[..., :2]  # (K, P, 2)
        surface = obs.person_radius_m + p.person_margin_m
        d = np.linalg.norm(path_world[:, :, None, :] - people, axis=-1).min(axis=2) - surface
        d_now = float(np.min(np.linalg.norm(now - pose[:2], axis=-1))) - surface
        return d, d_now

    def _report(self, info: PlanInfo, best: int) -> None:
        if self._prediction is not None:
            info.predictions_world = self._prediction[best].transpose(1, 0, 2).copy()
            info.prediction_ids = self._ids.copy()
            info.prediction_dt_s = float(self.params.step_s)
        info.diagnostics["people"] = float(len(self._index))
