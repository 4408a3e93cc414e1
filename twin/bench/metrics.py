"""Per-episode bench metrics, as the paper's Table 1 counts them and as the twin measures them.

Two evaluations side by side, labelled by suffix:
- `_instants`: the paper's (the authors' code, README.md "For the takeover"): centre distances at the
  dataset's 0.4 s instants after the takeover (episode times k x 0.4 s, k >= 1: the code checks after
  each of its steps, and its evaluation slices the robot's positions from step 8 on, so a start beside
  someone is not a collision); coll<0.21 / coll<0.31 are the code's distances < 0.2 m / < 0.3 m (the
  paper labels them 0.21 and 0.31), over the paper's episode: up to the first control step within the
  authors' 0.5 m of the goal, or the timeout.
- `_steps`: the twin's, from the episode's own metrics: centre distances < 0.21 m / < 0.31 m at every
  control step of the whole episode (which runs to 0.3 m of the goal).

success: the paper's, goal within 0.5 m (strict) and no instant centre distance < 0.2 m up to then;
`success_03` the same at the twin's 0.3 m; `success_twin` the twin's own (0.3 m, no contact, no step
collision). timeout: the episode ran out of time, not at the goal, with no collision (the authors' rule). FB: the
robot's path over the paper's episode, sampled at the instants as the person's is, longer than 1.25 x
the replaced person's path from the takeover to their goal (social_nav_env.py:655-660).
pred_ade_m / pred_fde_m: the planner's own forecasts of the people against what they then did
(`forecast_errors`), so that prediction errors can be tied to collisions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.bench.windows import STEP_S
from twin.episode import EpisodeResult, StepView

COLLISION_M = (0.2, 0.3)  # the authors' code; the paper's columns coll<0.21 and coll<0.31
FB_RATIO = 1.25
GOAL_TOLERANCES_M = (0.5, 0.3)  # the authors', the twin's
PLAN_PERCENTILES = (50, 90, 99)


class Recorder:
    """Step observer: per control step, the time, the robot's centre and its distance to the nearest person;
    the people's positions, and the planner's forecast of them where it reports one (`PlanInfo`)."""

    def __init__(self) -> None:
        self.t_s: list[float] = []
        self.xy: list[np.ndarray] = []
        self.nearest_m: list[float] = []  # inf while nobody is on stage
        self.people_ids: np.ndarray | None = None
        self.people_xy: list[np.ndarray] = []  # (P, 2) per step, NaN where off stage
        self.forecasts: list[tuple[int, np.ndarray, np.ndarray, float]] = []  # (step, ids, (H, T', 2), dt_s)

    def __call__(self, view: StepView) -> None:
        xy = np.asarray(view.observation.pose_world[:2], dtype=float).copy()
        on = view.people_visible
        nearest = float(np.min(np.hypot(*(view.people_xy[on] - xy).T))) if on.any() else math.inf
        self.t_s.append(float(view.t_s))
        self.xy.append(xy)
        self.nearest_m.append(nearest)
        if self.people_ids is None:
            self.people_ids = np.asarray(view.people_ids).copy()
        self.people_xy.append(np.where(on[:, None], view.people_xy, np.nan))
        info = view.info
        if info.predictions_world is not None and info.prediction_ids is not None and info.prediction_dt_s:
            forecast = (np.asarray(info.prediction_ids).copy(), np.asarray(info.predictions_world, dtype=float).copy())
            self.forecasts.append((len(self.t_s) - 1, *forecast, float(info.prediction_dt_s)))


def forecast_errors(record: Recorder) -> dict[str, float | int | None]:
    """How well the planner's forecasts matched what the people then did, in the closed loop.

    Every control step's forecast whose whole horizon lies inside the episode is scored against the
    replay, per forecast person who stays on stage throughout it: ADE, the mean distance over the
    horizon's steps, and FDE, the distance at its last step (m), each averaged over those
    (step, person) forecasts, whose number is `pred_count`. None where there is none (no forecast
    reported, or episodes shorter than a horizon). A forecast whose step is not a whole number of
    control periods (a planner's `step_s: 0.25` on the 0.1 s control period) falls between the
    recorded steps and is not scored.
    """
    empty = {"pred_ade_m": None, "pred_fde_m": None, "pred_count": 0}
    if not record.forecasts or len(record.t_s) < 2 or record.people_ids is None:
        return empty
    dt_ctrl = record.t_s[1] - record.t_s[0]
    truth = np.stack(record.people_xy)  # (N, P, 2)
    column = {int(pid): c for c, pid in enumerate(record.people_ids)}
    ade, fde = [], []
    for step, ids, pred, dt in record.forecasts:
        per = round(dt / dt_ctrl)
        if per < 1 or abs(per * dt_ctrl - dt) > 1e-9 * max(dt, 1.0):
            continue  # its times fall between the recorded control steps: not scored
        at = step + per * np.arange(1, pred.shape[1] + 1)  # (T,) the steps the forecast is for
        if at[-1] >= len(truth):
            continue
        real = truth[at][:, [column[int(pid)] for pid in ids]].transpose(1, 0, 2)  # (H, T, 2)
        err = np.hypot(*(pred - real).transpose(2, 0, 1))  # (H, T)
        whole = ~np.isnan(err).any(axis=1)
        ade.extend(err[whole].mean(axis=1))
        fde.extend(err[whole, -1])
    if not ade:
        return empty
    return {"pred_ade_m": float(np.mean(ade)), "pred_fde_m": float(np.mean(fde)), "pred_count": len(ade)}


def _first(mask: np.ndarray) -> int | None:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else None


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def path_ratio(robot_xy: np.ndarray, person_path_m: float) -> float:
    """Robot path length (sum of the segments of the (N, 2) polyline) over the person's path length."""
    if person_path_m <= 0:
        raise ValueError(f"path_ratio: the person's path must be > 0 m, got {person_path_m}")
    robot = float(np.hypot(*np.diff(robot_xy, axis=0).T).sum()) if len(robot_xy) > 1 else 0.0
    return robot / person_path_m


def episode_metrics(
    result: EpisodeResult, record: Recorder, goal_xy: np.ndarray, person_path_m: float, timeout_s: float
) -> dict[str, Any]:
    """The bench's columns for one episode that started (see the module docstring for each)."""
    m = result.metrics
    t = np.array(record.t_s)
    xy = np.array(record.xy).reshape(-1, 2)
    nearest = np.array(record.nearest_m)
    to_goal = np.hypot(*(xy - np.asarray(goal_xy)).T)
    instant = np.abs(t / STEP_S - np.round(t / STEP_S)) < 1e-6
    checked = instant & (t > STEP_S / 2)  # the instants the collision rule looks at: not the takeover
    out: dict[str, Any] = {}
    ends = {}
    for tol in GOAL_TOLERANCES_M:
        key = f"{round(tol * 10):02d}"
        at = _first((to_goal < tol) & (t <= timeout_s + 1e-9))
        ends[key] = len(t) - 1 if at is None else at
        span = np.arange(len(t)) <= ends[key]
        collided = bool(np.any(nearest[span & checked] < COLLISION_M[0]))
        out[f"reached_{key}"] = at is not None
        out[f"time_to_goal_{key}_s"] = None if at is None else float(t[at])
        out[f"success_{key}"] = at is not None and not collided
    # the paper's episode: to 0.5 m of the goal or the timeout
    span = np.arange(len(t)) <= ends["05"]
    paper = span & instant  # the robot's path is sampled from the takeover on, as the person's is
    first = {c: _first(span & checked & (nearest < c)) for c in COLLISION_M}
    coll20, coll30 = (first[c] is not None for c in COLLISION_M)
    sampled = np.vstack([xy[paper], xy[ends["05"]]]) if not instant[ends["05"]] else xy[paper]
    ratio = path_ratio(sampled, person_path_m)
    out.update(
        {
            "success": out.pop("success_05"),
            "timeout": m["termination"] == "timeout" and not out["reached_05"] and not coll20,
            "coll21_instants": coll20,
            "coll31_instants": coll30,
            "first_coll21_instants_s": None if first[COLLISION_M[0]] is None else float(t[first[COLLISION_M[0]]]),
            "first_coll31_instants_s": None if first[COLLISION_M[1]] is None else float(t[first[COLLISION_M[1]]]),
            "min_dist_instants_m": _finite(float(nearest[span & checked].min())) if (span & checked).any() else None,
            "coll21_steps": bool(m["collision_021"]),
            "coll31_steps": bool(m["collision_031"]),
            "min_dist_steps_m": m["min_person_distance_m"],
            "success_twin": bool(m["success"]),
            "person_contact": bool(m["person_contact"]),
            "obstacle_contact": bool(m["obstacle_contact"]),  # the robot touched a wall (the scenes split)
            "robot_path_m": ratio * person_path_m,
            "person_path_m": float(person_path_m),
            "path_ratio": ratio,
            "fb": ratio > FB_RATIO,
            "termination": m["termination"],
            "tipped_over": m["termination"] == "tipped_over",  # people knocked the robot over (tangible)
            "sim_time_s": m["sim_time_s"],
            "steps": m["steps"],
        }
    )
    out.update(plan_times(result.plan_ms))
    out.update(forecast_errors(record))
    return out


def plan_times(plan_ms: list[float]) -> dict[str, float | None]:
    """Wall-clock planner time per step (ms): percentiles, the mean and the maximum."""
    if not plan_ms:
        return {**{f"plan_ms_p{q}": None for q in PLAN_PERCENTILES}, "plan_ms_mean": None, "plan_ms_max": None}
    a = np.asarray(plan_ms, dtype=float)
    return {
        **{f"plan_ms_p{q}": float(np.percentile(a, q)) for q in PLAN_PERCENTILES},
        "plan_ms_mean": float(a.mean()),
        "plan_ms_max": float(a.max()),
    }


def max_fb(rows: list[dict[str, Any]]) -> float | None:
    """maxFB: the largest path ratio among the rows that have one (the authors' `evaluate`)."""
    ratios = [r["path_ratio"] for r in rows if r.get("path_ratio") is not None]
    return max(ratios) if ratios else None
