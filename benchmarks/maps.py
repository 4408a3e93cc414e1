"""An occupancy map in MuJoCo: merged boxes (what `{type: map}` builds, twin/rosmap.py) against a
height field, for the lidar's scan and the model's compile.

Prints one JSON object. The map: a 20 m x 20 m floor plan of 0.05 m cells (400 x 400), outer walls
and a 4 x 4 grid of rooms with doorways, walls 0.15 m thick and 1 m high, plus 40 random pillars; the
lidar at its height (0.637 m) at 25 places inside the rooms casts the twin's scan (800 beams, 12 m,
`mj_multiRay`, groups 0 and 1, as `twin.lidar`). Both models hold only the map and a floor. Medians
over `--repeats` rounds (default 5); each round scans every place with both models in turn, so that a load change
hits them alike. Run: `.venv/bin/python benchmarks/maps.py [--repeats 5]`.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from twin import rosmap  # noqa: E402

RES, SIZE, WALL, HEIGHT, LIDAR_Z = 0.05, 400, 3, 1.0, 0.637


def floor_plan(seed: int = 0) -> np.ndarray:
    """(400, 400) bool occupied cells: outer walls, a 4 x 4 grid of rooms with 1 m doorways, pillars."""
    occ = np.zeros((SIZE, SIZE), dtype=bool)
    occ[:WALL], occ[-WALL:], occ[:, :WALL], occ[:, -WALL:] = True, True, True, True
    for k in range(1, 4):
        line = k * SIZE // 4
        occ[line : line + WALL] = True
        occ[:, line : line + WALL] = True
        for j in range(4):  # a doorway in every wall segment between rooms
            mid = j * SIZE // 4 + SIZE // 8
            occ[line : line + WALL, mid - 10 : mid + 10] = False
            occ[mid - 10 : mid + 10, line : line + WALL] = False
    rng = np.random.default_rng(seed)
    for r, c in rng.integers(20, SIZE - 20, size=(40, 2)):
        occ[r : r + 6, c : c + 6] = True
    return occ


def boxes_xml(occ: np.ndarray) -> tuple[str, int]:
    grid = rosmap.RosMap(occ, RES, (0.0, 0.0), 0.0)
    geoms = [
        f'<geom type="box" pos="{x} {y} {HEIGHT / 2}" size="{sx / 2} {sy / 2} {HEIGHT / 2}"/>'
        for (x, y), (sx, sy), _ in rosmap.boxes(grid)
    ]
    body = "\n".join(geoms)
    return f'<mujoco><worldbody><geom type="plane" size="30 30 0.1"/>{body}</worldbody></mujoco>', len(geoms)


def hfield_xml(occ: np.ndarray) -> str:
    # one sample per cell centre; MuJoCo's hfield spans [-size_x, size_x] around its geom, row 0 at -y
    half = SIZE * RES / 2
    data = " ".join("1" if v else "0" for v in occ.ravel())
    return (
        f'<mujoco><asset><hfield name="map" nrow="{SIZE}" ncol="{SIZE}" size="{half} {half} {HEIGHT} 0.01" '
        f'elevation="{data}"/></asset><worldbody><geom type="plane" size="30 30 0.1"/>'
        f'<geom type="hfield" hfield="map" pos="{half} {half} 0"/></worldbody></mujoco>'
    )


def places(occ: np.ndarray, n: int = 25, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        r, c = rng.integers(10, SIZE - 10, size=2)
        if not occ[r - 8 : r + 8, c - 8 : c + 8].any():
            out.append(((c + 0.5) * RES, (r + 0.5) * RES, LIDAR_Z))
    return np.array(out)


def scan(model: mujoco.MjModel, data: mujoco.MjData, origin: np.ndarray, vec: np.ndarray) -> np.ndarray:
    geomid = np.empty(len(vec) // 3, dtype=np.int32)
    dist = np.empty(len(vec) // 3)
    groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    groups[[0, 1]] = 1
    mujoco.mj_multiRay(model, data, origin, vec, groups, 1, -1, geomid, dist, None, len(dist), 12.0)
    return dist


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)  # the height field takes about 10 s a round
    args = parser.parse_args()
    occ = floor_plan()
    box_text, n_boxes = boxes_xml(occ)
    hf_text = hfield_xml(occ)
    t0 = time.perf_counter()
    box_model = mujoco.MjModel.from_xml_string(box_text)
    box_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    hf_model = mujoco.MjModel.from_xml_string(hf_text)
    hf_compile = time.perf_counter() - t0
    models = {"boxes": box_model, "hfield": hf_model}
    datas = {k: mujoco.MjData(m) for k, m in models.items()}
    for k in models:
        mujoco.mj_forward(models[k], datas[k])
    angles = 2 * np.pi * np.arange(800) / 800
    vec = np.stack([np.cos(angles), np.sin(angles), np.zeros(800)], axis=1).ravel()
    where = places(occ)
    # the same walls in both, but not the same shape: a height field's samples are vertices, so its walls
    # are ramps a cell wide at the foot, and the ranges differ by a few cells (median_range_difference_m)
    agree = []
    for p in where:
        a, b = scan(box_model, datas["boxes"], p, vec), scan(hf_model, datas["hfield"], p, vec)
        both = (a > 0) & (b > 0)
        agree.append(float(np.median(np.abs(a[both] - b[both]))) if both.any() else float("nan"))
    times: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(args.repeats):
        for k in models:
            t0 = time.perf_counter()
            for p in where:
                scan(models[k], datas[k], p, vec)
            times[k].append((time.perf_counter() - t0) / len(where) * 1e3)
    ms = {k: statistics.median(v) for k, v in times.items()}
    print(
        json.dumps(
            {
                "python": platform.python_version(),
                "mujoco": mujoco.__version__,
                "machine": platform.machine(),
                "repeats": args.repeats,
                "cells": int(occ.size),
                "occupied_cells": int(occ.sum()),
                "boxes": n_boxes,
                "scan_ms": ms,
                "hfield_over_boxes_scan_ratio": ms["hfield"] / ms["boxes"],
                "compile_s": {"boxes": box_compile, "hfield": hf_compile},
                "median_range_difference_m": float(np.nanmedian(agree)),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
