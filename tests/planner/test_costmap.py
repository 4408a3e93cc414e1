"""The local costmap: the bounded distance transform against brute force, the inflation profile,
look-ups, the static map resampled into the window, people's returns removed (the compiled passes of
`planner.costmap_kernel` against the numpy expressions that define them)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner.api import OccupancyGrid
from planner.costmap import (
    CostmapBuilder,
    CostmapParams,
    LocalCostmap,
    distance_transform,
    profile,
    remove_near,
    resample,
    scan_points_world,
    squared_distance_transform,
)


@pytest.mark.parametrize("seed", range(6))
def test_distance_transform_is_exact_within_reach(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((31, 47)) < [0.0, 0.002, 0.01, 0.03, 0.1, 0.3][seed]
    n = int(rng.integers(1, 10))
    d = distance_transform(occ, n)
    rows, cols = np.nonzero(occ)
    gy, gx = np.mgrid[0:31, 0:47]
    if len(rows):
        brute = np.sqrt(((gy[..., None] - rows) ** 2 + (gx[..., None] - cols) ** 2).min(-1))
    else:
        brute = np.full(occ.shape, np.inf)
    brute[brute > n] = np.inf
    np.testing.assert_array_equal(d, brute.astype(np.float32))


def _brute_squared(occ: np.ndarray, n: int) -> np.ndarray:
    """Squared distance in cells to the nearest occupied cell, +inf beyond n (float32), by brute force."""
    rows, cols = np.nonzero(occ)
    gy, gx = np.mgrid[0 : occ.shape[0], 0 : occ.shape[1]]
    if not len(rows):
        return np.full(occ.shape, np.inf, np.float32)
    d2 = ((gy[..., None] - rows) ** 2 + (gx[..., None] - cols) ** 2).min(-1).astype(np.float64)
    d2[d2 > max(n, 0) ** 2] = np.inf
    return d2.astype(np.float32)


@pytest.mark.parametrize("seed", range(40))
def test_squared_distance_transform_is_exact_on_odd_grids(seed):
    # shapes of one row or column, grids narrower than the reach, empty and full grids, n <= 0,
    # obstacles in clusters (the envelope's many pops) and lines (walls seen by the lidar)
    rng = np.random.default_rng(100 + seed)
    shape = tuple(int(v) for v in rng.integers(1, 40, 2))
    kind = seed % 5
    if kind == 0:
        occ = rng.random(shape) < rng.choice([0.0, 1.0, 0.5])
    elif kind == 1:
        occ = np.zeros(shape, bool)
        occ[int(rng.integers(shape[0])), :] = True
    elif kind == 2:
        occ = np.zeros(shape, bool)
        r, c = (int(rng.integers(k)) for k in shape)
        block = (slice(max(r - 2, 0), r + 3), slice(max(c - 2, 0), c + 3))
        occ[block] = rng.random(occ[block].shape) < 0.6
    else:
        occ = rng.random(shape) < rng.choice([0.005, 0.02, 0.1, 0.3])
    n = int(rng.integers(-2, 50))
    got = squared_distance_transform(occ, n)
    assert got.dtype == np.float32 and got.shape == occ.shape
    np.testing.assert_array_equal(got, _brute_squared(occ, n))


def test_squared_distance_transform_on_the_planners_window():
    # the window MPPI builds (172 x 172 cells, reach 14 cells) with a scan's worth of returns
    rng = np.random.default_rng(7)
    occ = np.zeros((172, 172), bool)
    occ[rng.integers(0, 172, 600), rng.integers(0, 172, 600)] = True
    occ[40, 10:150] = True  # a wall
    np.testing.assert_array_equal(squared_distance_transform(occ, 14), _brute_squared(occ, 14))


def test_squared_distance_transform_refuses_a_grid_that_is_not_2d():
    with pytest.raises(ValueError, match="2-D grid"):
        squared_distance_transform(np.zeros((2, 3, 4), bool), 3)


def test_remove_near_keeps_what_numpy_keeps():
    # the definition: keep where the float64 squared distance ((p - c) ** 2).sum(-1) exceeds r^2 for
    # every centre; points exactly on the radius, a NaN point (never farther: removed), inf points
    rng = np.random.default_rng(3)
    for _ in range(200):
        centres = rng.normal(size=(int(rng.integers(1, 6)), 2))
        pts = rng.normal(size=(int(rng.integers(1, 60)), 2)) * 2.0
        pts[0] = centres[0] + [0.35, 0.0]
        pts[-1, int(rng.integers(2))] = rng.choice([np.nan, np.inf, 0.1])
        want = pts[(((pts[:, None, :] - centres[None, :, :]) ** 2).sum(-1) > 0.35 * 0.35).all(axis=1)]
        np.testing.assert_array_equal(remove_near(pts, centres, 0.35), want)


def test_costs_beyond_reach_are_zero_and_the_ring_is_free():
    b = CostmapBuilder(CostmapParams(), 0.178, 1.0)
    cm = b.build(np.zeros(2), np.array([[0.02, 0.02], [-2.0, -2.0]]), None)
    cost, d2 = cm.cost.numpy(), cm.squared_cells
    inner = (slice(1, -1), slice(1, -1))
    # every inner cell: the profile's value at its distance, 0 where nothing is within reach
    want = np.where(np.isfinite(d2), b._table[np.minimum(d2, len(b._table) - 1).astype(np.int64)], 0.0)
    np.testing.assert_array_equal(cost[inner], want[inner].astype(np.float32))
    assert (cost[0] == 0).all() and (cost[-1] == 0).all() and (cost[:, 0] == 0).all() and (cost[:, -1] == 0).all()
    assert np.isinf(d2).any() and (cost[inner][np.isinf(d2[inner])] == 0).all()


def test_profile_by_hand():
    # lethal within 0.228 m (0.178 + 0.05), exp(-6 (d - 0.228)) out to 0.228 + 0.4, then 0
    p = CostmapParams()
    d = np.array([0.0, 0.228, 0.328, 0.628, 0.629])
    np.testing.assert_allclose(profile(d, 0.228, p), [1000.0, 1000.0, math.exp(-0.6), math.exp(-2.4), 0.0])


def test_builder_window_and_lookup():
    b = CostmapBuilder(CostmapParams(), robot_radius_m=0.178, reach_m=3.36)
    # half size 3.36 + 0.228 + 0.4 + 0.3 = 4.288 m -> 172 cells of 5 cm
    assert b.cells == 172
    cm = b.build(np.array([10.0, -3.0]), np.array([[11.02, -2.98]]), None)
    assert cm.cost.shape == (172, 172) and cm.cost.dtype == torch.float32
    # the window is snapped to the cell grid and contains the robot
    assert cm.origin_xy[0] / 0.05 == pytest.approx(round(cm.origin_xy[0] / 0.05))
    q = torch.tensor([[11.02, -2.98], [11.32, -2.98], [11.72, -2.98], [100.0, 0.0]])
    cost = cm.lookup(q).numpy()
    assert cost[0] == 1000.0
    assert cost[1] == pytest.approx(math.exp(-6.0 * (0.3 - 0.228)), rel=1e-4)
    assert cost[2] == 0.0  # 0.7 m away: beyond the band
    assert cost[3] == 0.0  # outside the window
    col, row = (np.floor((np.array([11.02, -2.98]) - cm.origin_xy) / 0.05)).astype(int)
    assert cm.distance_m[row, col] == 0.0 and cm.distance_m[row, col + 2] == pytest.approx(0.1)


def test_static_map_is_resampled_into_the_window():
    occ = np.zeros((40, 40), bool)
    occ[20, 10:30] = True  # 0.1 m cells from (0, 0): a wall along x from 1 to 3 m, y 2.0-2.1 m
    grid = OccupancyGrid(np.zeros(2), 0.1, occ)
    window = resample(grid, np.array([-1.0, -1.0]), 0.05, 80)
    # static cell (20, 10) covers x 1.0-1.1, y 2.0-2.1 -> window cells cols 40-41, rows 60-61
    assert window[60:62, 40:42].all() and window.sum() == 2 * 2 * 20
    b = CostmapBuilder(CostmapParams(), 0.178, 1.0)
    cm = b.build(np.array([1.5, 1.5]), np.zeros((0, 2)), grid)
    assert float(cm.lookup(torch.tensor([[1.5, 2.05]]))[0]) == 1000.0
    assert float(cm.lookup(torch.tensor([[1.5, 1.0]]))[0]) == 0.0


def test_people_returns_are_removed_and_scan_points_go_to_the_world():
    pts = np.array([[1.0, 0.0], [1.3, 0.0], [3.0, 0.0]])
    kept = remove_near(pts, np.array([[1.1, 0.0]]), 0.35)
    np.testing.assert_array_equal(kept, [[3.0, 0.0]])
    np.testing.assert_array_equal(remove_near(pts, np.zeros((0, 2)), 0.35), pts)
    # robot at (1, 2) heading +y: a point 1 m ahead is at (1, 3)
    np.testing.assert_allclose(
        scan_points_world(np.array([1.0, 2.0, math.pi / 2]), np.array([[1.0, 0.0]])), [[1.0, 3.0]], atol=1e-12
    )


def _eager_lookup(cm, xy: torch.Tensor) -> torch.Tensor:
    """The cost under points (..., 2) as eager PyTorch computes it (the compiled lookup's definition)."""
    rows, cols = cm.cost.shape
    inv = 1.0 / cm.resolution_m
    c = torch.floor((xy[..., 0] - cm.origin_xy[0]) * inv).long().clamp_(0, cols - 1)
    r = torch.floor((xy[..., 1] - cm.origin_xy[1]) * inv).long().clamp_(0, rows - 1)
    return torch.index_select(cm.cost.reshape(-1), 0, (r * cols + c).reshape(-1)).view(c.shape)


def _eager_chord_points(start: torch.Tensor, states: torch.Tensor, substeps: int) -> torch.Tensor:
    """(K, T * S, 2) the S points along each step's chord, by torch.lerp."""
    robot = states[..., :2]
    k, t_len = robot.shape[:2]
    prev = torch.cat([start[:2].expand(k, 1, 2), robot[:, :-1]], dim=1)
    fractions = (torch.arange(1, substeps + 1, dtype=torch.float32) / substeps).tolist()
    return torch.stack([torch.lerp(prev, robot, w) for w in fractions], dim=2).reshape(k, t_len * substeps, 2)


@pytest.mark.parametrize("substeps", [1, 2, 3, 4, 5, 7])
def test_costs_along_the_chords_are_the_eager_lookups_bit_for_bit(substeps):
    # plans wandering over the window and out of it, a wall and scattered returns in the map
    rng = np.random.default_rng(substeps)
    builder = CostmapBuilder(CostmapParams(), 0.178, 3.36)
    walls = np.stack([np.linspace(-3, 3, 200), np.full(200, 1.3)], 1)
    cm = builder.build(np.array([0.3, -0.2]), np.concatenate([walls, rng.normal(size=(300, 2)) * 2]), None)
    g = torch.Generator().manual_seed(substeps)
    start = torch.tensor([0.3, -0.2, 0.4])
    steps = torch.randn(64, 12, 3, generator=g) * torch.tensor([0.4, 0.4, 0.2])
    states = start + steps.cumsum(1)
    states[5, 3:, :2] += 9.0  # leaves the window after step 3: clamped onto its free ring
    fractions = np.arange(1, substeps + 1, dtype=np.float32) / np.float32(substeps)
    want = _eager_lookup(cm, _eager_chord_points(start, states, substeps))
    got = cm.along(start, states, fractions)
    assert got.dtype == torch.float32 and got.shape == (64, 12 * substeps)
    assert torch.equal(got, want)
    assert torch.equal(cm.along(start, states[:, :, :2], fractions), want)  # positions only, strided
    assert want[5, 4 * substeps :].eq(0).all() and (want > 0).any() and want.eq(1000.0).any()


def test_lookup_is_the_eager_lookup_bit_for_bit():
    rng = np.random.default_rng(11)
    returns = rng.normal(size=(400, 2)) * 3 + [5, 2]
    cm = CostmapBuilder(CostmapParams(), 0.178, 3.36).build(np.array([5.0, 2.0]), returns, None)
    xy = torch.from_numpy((rng.normal(size=(7, 33, 2)) * 3 + [5, 2]).astype(np.float32))
    assert torch.equal(cm.lookup(xy), _eager_lookup(cm, xy))
    assert torch.equal(cm.lookup(xy[:, ::2]), _eager_lookup(cm, xy[:, ::2]))  # a strided view
    assert cm.lookup(xy).shape == (7, 33)


def _fma_lerp_torch() -> bool:
    """Whether this torch runs its CPU kernels with FMA (AVX2 / AVX-512 builds): there eager
    torch.lerp rounds once, as `costmap_kernel.along` does everywhere."""
    return torch.backends.cpu.get_cpu_capability() in ("AVX2", "AVX512")


@pytest.mark.skipif(not _fma_lerp_torch(), reason="eager torch.lerp rounds twice without FMA kernels")
@pytest.mark.parametrize("substeps", [2, 3, 5, 7])
def test_chord_points_round_as_torch_lerp_on_cells_one_ulp_wide(substeps):
    # a one-row map over x in [0.25, 0.5) with cells of 2^-24 m, two float32 ulps there (x - 0.25 and
    # its scaling are exact), costing the low 12 bits of their column; plans whose steps cross from
    # [0.125, 0.25) into [0.25, 0.5) and back, so that the product in the lerp is as coarse as its
    # sum: a chord point rounded any other way (no FMA, from the far end, in float64) lands in
    # another cell and shows in its cost (points below 0.25 all fall in the first cell)
    cells = 2**22
    cost = (torch.arange(cells, dtype=torch.float32) % 4096).reshape(1, cells)
    cm = LocalCostmap((0.25, 0.0), 2.0**-24, cost, np.zeros((1, 1), np.float32))
    g = torch.Generator().manual_seed(substeps)
    low = 0.125 + torch.rand(400, 6, generator=g) * 0.125
    high = 0.25 + torch.rand(400, 6, generator=g) * 0.25
    xs = torch.stack([low, high], 2).reshape(400, 12)
    start = torch.tensor([0.2, 0.0, 0.0])
    states = torch.stack([xs, torch.zeros(400, 12), torch.zeros(400, 12)], -1)
    fractions = np.arange(1, substeps + 1, dtype=np.float32) / np.float32(substeps)
    want = _eager_lookup(cm, _eager_chord_points(start, states, substeps))
    assert torch.equal(cm.along(start, states, fractions), want)
    # the map does resolve a rounding: the chord points rounded twice land elsewhere
    robot = states[..., :2]
    prev = torch.cat([start[:2].expand(400, 1, 2), robot[:, :-1]], dim=1)
    unfused = torch.stack([prev + float(w) * (robot - prev) for w in fractions], dim=2).reshape(400, -1, 2)
    assert not torch.equal(_eager_lookup(cm, unfused), want)


def test_lookup_on_the_cell_edges_is_the_eager_lookup():
    # points one float32 step either side of, and on, every cell edge of a window a few metres from
    # the origin, each cell costing its own index: a cell rule in float64, or by division, differs
    b = CostmapBuilder(CostmapParams(), 0.178, 3.36)
    built = b.build(np.array([3.3, -7.1]), np.zeros((0, 2)), None)
    index = torch.arange(built.cost.numel(), dtype=torch.float32).reshape(built.cost.shape)
    cm = LocalCostmap(built.origin_xy, built.resolution_m, index, built.squared_cells)
    k = np.arange(1, cm.cost.shape[1] - 1)
    edge = np.float32(cm.origin_xy[0] + k * cm.resolution_m)
    x = np.concatenate([np.nextafter(edge, -np.inf), edge, np.nextafter(edge, np.inf)])
    for y in (np.float32(cm.origin_xy[1] + 41.5 * cm.resolution_m), np.float32(cm.origin_xy[1] + 41 * cm.resolution_m)):
        xy = torch.from_numpy(np.stack([x, np.full_like(x, y)], 1))
        assert torch.equal(cm.lookup(xy), _eager_lookup(cm, xy))
        assert torch.equal(cm.lookup(xy[:, [1, 0]]), _eager_lookup(cm, xy[:, [1, 0]]))  # edges in y


def test_lookups_refuse_what_the_kernels_cannot_read():
    cm = CostmapBuilder(CostmapParams(), 0.178, 1.0).build(np.zeros(2), np.zeros((0, 2)), None)
    with pytest.raises(TypeError, match="float32"):
        cm.lookup(torch.zeros(3, 2, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"\(N, >=2\)"):
        cm.lookup(torch.zeros(3, 1))
    with pytest.raises(ValueError, match=r"\(N, N, >=2\)"):
        cm.along(torch.zeros(3), torch.zeros(4, 5, 1), np.ones(1, np.float32))
    with pytest.raises(ValueError, match="start"):
        cm.along(torch.zeros(1), torch.zeros(4, 5, 3), np.ones(1, np.float32))
    with pytest.raises(ValueError, match="x, y"):
        cm.lookup(torch.tensor(0.0))
    assert cm.lookup(torch.tensor([0.02, 0.02])).shape == ()  # one point
    # (x, y, yaw) points: x and y are read
    xyz = torch.tensor([[0.02, 0.02, 9.0]])
    assert torch.equal(cm.lookup(xyz), cm.lookup(xyz[:, :2]))
    with pytest.raises(ValueError, match=r"\(M, 2\) and \(H, 2\)"):
        remove_near(np.zeros((4, 3)), np.zeros((1, 2)), 0.3)
    with pytest.raises(ValueError, match=r"\(M, 2\) and \(H, 2\)"):
        remove_near(np.zeros((4, 2)), np.zeros((1, 1)), 0.3)


def test_squared_distance_transform_takes_any_bound():
    # a bound past the grid's diagonal (even one whose square overflows 64 bits) is no bound
    occ = np.zeros((7, 9), bool)
    occ[2, 3] = True
    np.testing.assert_array_equal(squared_distance_transform(occ, 2**62), _brute_squared(occ, 100))
