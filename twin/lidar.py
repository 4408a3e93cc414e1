"""The simulated 2D lidar (Slamtec RPLIDAR A2M8 defaults): one `mj_multiRay` call per scan.

Only this module casts rays. Beams start at the robot's `lidar` site and lie in the site's xy
plane (so they tilt with the robot, as on the real one). The robot never sees itself: rays see
geom groups 0 (world) and 1 (people) only, and the robot's geoms are in groups 2 and 3 (parked,
off-stage people are in group 5, `names.GROUP_PARKED`, which the rays skip).

Ranges follow REP 117: +inf where no return within range_max, -inf where the return is closer
than range_min. Gaussian range noise is ours (MuJoCo's sensor noise could not be seeded), drawn
from the episode's generator.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twin import names
from twin.scenario import Lidar as LidarConfig

_VISIBLE_GROUPS = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
_VISIBLE_GROUPS[[names.GROUP_WORLD, names.GROUP_PEOPLE]] = 1


class Lidar:
    """A 360-degree scanner at a site, beams evenly spaced from -pi (REP 103 / ROS driver layout)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        site_id: int,
        base_body_id: int,
        config: LidarConfig,
        rng: np.random.Generator,
    ) -> None:
        self._model, self._data, self._site = model, data, site_id
        self.config = config
        self._rng = rng
        n = config.beams
        self.angle_increment_rad = 2 * math.pi / n
        # centred on 0 (the lidar's own forward) so that beam n/2 is exactly 0; angle_min ~ -pi
        self.angles_rad = self.angle_increment_rad * (np.arange(n) - n // 2)  # (R,) lidar frame
        self.angle_min_rad = float(self.angles_rad[0])
        # unit directions in the site frame, (R, 3); rotated to the world frame each scan
        self._dirs_site = np.stack([np.cos(self.angles_rad), np.sin(self.angles_rad), np.zeros(n)], axis=1)
        self._vec = np.empty(3 * n)
        self._dist = np.empty(n)
        self._geomid = np.empty(n, dtype=np.int32)
        # the scan frame in the base frame: rigidly attached, so computed once. The recorder's
        # base_link -> laser transform is this pose; the planner sees its x, y and yaw.
        self.position_in_base_m, rot = site_in_body(model, site_id, base_body_id)  # (3,), (3, 3)
        self.quat_in_base_wxyz = np.zeros(4)
        mujoco.mju_mat2Quat(self.quat_in_base_wxyz, rot.ravel())
        self.origin_base = self.position_in_base_m[:2].copy()
        self.yaw_in_base_rad = math.atan2(rot[1, 0], rot[0, 0])

    @property
    def angles_in_base_rad(self) -> np.ndarray:
        """Beam directions in the robot (base) frame, wrapped to [-pi, pi), (R,)."""
        a = self.angles_rad + self.yaw_in_base_rad
        return (a + math.pi) % (2 * math.pi) - math.pi

    def scan(self) -> np.ndarray:
        """Cast all beams from the current kinematics; returns ranges (R,) in metres."""
        m, d, cfg = self._model, self._data, self.config
        xmat = d.site_xmat[self._site].reshape(3, 3)
        np.matmul(self._dirs_site, xmat.T, out=self._vec.reshape(-1, 3))
        mujoco.mj_multiRay(
            m,
            d,
            d.site_xpos[self._site],
            self._vec,
            _VISIBLE_GROUPS,
            1,
            -1,
            self._geomid,
            self._dist,
            None,
            cfg.beams,
            cfg.range_max_m,
        )
        ranges = self._dist.copy()
        hit = self._geomid >= 0
        if cfg.noise_sigma_m > 0:
            # noise is drawn for every beam, hit or not, so the stream of draws (and hence every
            # later scan) does not depend on what the beams happened to hit
            noise = self._rng.normal(0.0, cfg.noise_sigma_m, size=cfg.beams)
            ranges = ranges + noise
        ranges[~hit] = math.inf
        ranges[hit & (ranges > cfg.range_max_m)] = math.inf
        ranges[hit & (ranges < cfg.range_min_m)] = -math.inf
        return ranges


def site_in_body(model: mujoco.MjModel, site_id: int, body_id: int) -> tuple[np.ndarray, np.ndarray]:
    """A site's position (3,) and rotation matrix (3, 3) in a body's frame, at the model's reference
    pose (a scratch MjData: the episode's data is never touched)."""
    scratch = mujoco.MjData(model)
    scratch.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, scratch)
    body_rot = scratch.xmat[body_id].reshape(3, 3)
    offset = body_rot.T @ (scratch.site_xpos[site_id] - scratch.xpos[body_id])
    return offset, body_rot.T @ scratch.site_xmat[site_id].reshape(3, 3)
