"""Reused worlds: an episode on a reset, re-placed world is bit-identical to one on a freshly compiled world."""

from __future__ import annotations

import numpy as np

from tests.helpers import require_data_dir
from twin.bench import episodes, windows, worlds


def test_reused_worlds_give_the_fresh_worlds_episodes_bit_for_bit() -> None:
    d = require_data_dir()
    w = windows.file_windows(d, "univ/test/students001.txt")[0]
    cache = worlds.WorldCache()
    # two candidates of one window: the same number of people replayed (one world), two starts
    for ped in w.candidates[:2]:
        fresh = episodes.build(
            w, ped, "constant", {"v_mps": 0.6, "w_radps": 0.3}, tangible=True, seed=1, data_dir=d, timeout_s=2.0
        )
        reused = episodes.build(
            w,
            ped,
            "constant",
            {"v_mps": 0.6, "w_radps": 0.3},
            tangible=True,
            seed=1,
            data_dir=d,
            timeout_s=2.0,
            world_factory=cache,
        )
        assert np.array_equal(fresh.episode.world.data.qpos, reused.episode.world.data.qpos)
        a, b = fresh.episode.run(), reused.episode.run()
        assert np.array_equal(a.final_state, b.final_state)
        assert a.metrics == b.metrics
    assert cache.compiled == 1
    assert len(w.candidates) >= 2


def test_a_scenes_world_is_reused_with_its_obstacles_and_never_for_an_empty_floor() -> None:
    d = require_data_dir()
    w = next(w for w in windows.split_windows(d, "scenes") if len(w.candidates) >= 2)
    cache = worlds.WorldCache()
    for ped in w.candidates[:2]:
        kw = dict(tangible=True, seed=2, data_dir=d, timeout_s=2.0, scenes=True)
        fresh = episodes.build(w, ped, "constant", {"v_mps": 0.6}, **kw)
        reused = episodes.build(w, ped, "constant", {"v_mps": 0.6}, world_factory=cache, **kw)
        assert len(reused.episode.world.obstacle_geoms) > 0
        a, b = fresh.episode.run(), reused.episode.run()
        assert np.array_equal(a.final_state, b.final_state) and a.metrics == b.metrics
    assert cache.compiled == 1
    # the same window on an empty floor: another model, compiled anew
    bare = episodes.build(
        w, w.candidates[0], "constant", {}, tangible=True, seed=2, data_dir=d, timeout_s=0.1, world_factory=cache
    )
    assert cache.compiled == 2 and len(bare.episode.world.obstacle_geoms) == 0


def test_a_reused_world_of_legged_people_keeps_its_swinging_limbs() -> None:
    # mj_setConst, which a new start pose needs, recomputes the geom frame flags and the bounding-volume
    # trees the world set for swinging limbs; they are set again, so the episode is the fresh world's
    from pathlib import Path

    from tests.helpers import REPO
    from twin import scenario
    from twin.episode import Episode

    sc, p = scenario.load(REPO / "scenarios" / "default.yaml")
    assert sc.people.body == "legged" and sc.people.tangible
    sc = sc.model_copy(update={"timeout_s": 3.0})
    cache = worlds.WorldCache()
    fresh, reused = Episode.build(sc, Path(p), None), Episode.build(sc, Path(p), None, world_factory=cache)
    for name in ("geom_sameframe", "bvh_aabb", "geom_contype", "geom_group"):
        assert np.array_equal(getattr(fresh.world.model, name), getattr(reused.world.model, name)), name
    a, b = fresh.run(), reused.run()
    assert np.array_equal(a.final_state, b.final_state) and a.metrics == b.metrics
