"""Compiled worlds reused across a worker's episodes: the bench's setup cost is mostly compiling the world.

A bench episode's world depends on the scenario only through the number of people replayed, the
settings of their bodies and of the physics, and the obstacles (none, or a `scenes` split's recording's:
one set per recording); where the robot starts is state, not model. So a worker compiles one world
per such key, with the robot at the origin, and each episode resets it (`mj_resetData`) and puts the
robot's free joint at its start pose: the state a freshly compiled world starts in. The key fixes
the model, so a row does not depend on which episodes a worker ran before it.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import mujoco

from twin import scenario as scenario_mod
from twin import world as world_mod


class WorldCache:
    """`world(scenario, people_count)`: a world for the scenario, at its start state (an `Episode.build` factory)."""

    def __init__(self, maxsize: int = 64) -> None:
        # the UNIV windows replay 58 to 123 people, 55 distinct counts: all fit, at about 12 MB resident each
        self.maxsize = maxsize
        self._worlds: OrderedDict[tuple, world_mod.World] = OrderedDict()
        self.compiled = 0  # how many worlds were compiled (the rest were reused)

    def __call__(self, scenario: scenario_mod.Scenario, people_count: int) -> world_mod.World:
        scenario_mod.require_resolved(scenario, "a cached world")
        p = scenario.people
        key = (
            people_count,
            scenario.physics.model_dump_json(),
            None if p is None else (p.radius_m, p.height_m, p.tangible, p.body),
            tuple(o.model_dump_json() for o in scenario.obstacles),
            tuple(v.model_dump_json() for v in scenario.visuals),
        )
        world = self._worlds.get(key)
        if world is None:
            world = world_mod.build(_at_origin(scenario), people_count)
            self.compiled += 1
            self._worlds[key] = world
            if len(self._worlds) > self.maxsize:
                self._worlds.popitem(last=False)
        else:
            self._worlds.move_to_end(key)
        _start(world, scenario.robot.start)
        return world


def _at_origin(scenario: scenario_mod.Scenario) -> scenario_mod.Scenario:
    # the compiled model must not depend on the first scenario of its key (the start pose and the goal only
    # place the robot and the renderer's bounds)
    robot = scenario.robot.model_copy(update={"start": scenario_mod.RobotStart()})
    return scenario.model_copy(update={"robot": robot, "goal": scenario_mod.Goal(x=1.0, y=0.0)})


def _start(world: world_mod.World, start: scenario_mod.RobotStart) -> None:
    """Reset the world's state and place the robot's free joint at `start` (x, y, yaw; its resting height)."""
    model, data = world.model, world.data
    adr = int(model.jnt_qposadr[model.body_jntadr[world.robot_root_body]])
    model.qpos0[adr : adr + 2] = (start.x, start.y)  # the compiled resting height stays at adr + 2
    model.qpos0[adr + 3 : adr + 7] = [math.cos(start.yaw_rad / 2), 0.0, 0.0, math.sin(start.yaw_rad / 2)]
    mujoco.mju_normalize4(model.qpos0[adr + 3 : adr + 7])  # as the compiler normalizes a body's quat
    # the compiler derives constants at qpos0 (the solver's inverse weights among them): recomputed here for
    # this start, as compiling the episode's own world would
    world_mod.set_constants(world)
    mujoco.mj_resetData(model, data)
