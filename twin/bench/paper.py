"""The paper's Table 1 (UNIV benchmark, 412 windows x 10 picks, LoCoBot dynamics; Moder et al.,
"Navigating the Human Maze", Table 1 (a) and (b)), as reported: means over the 10 evaluations, in %
(maxFB as a percentage of the person's path) and ms per step on an RTX 2080Ti.

Keys are the twin's planner names (the RL baselines': `td3`, `td3-bc`, `cql`, trained in the twin by
`twin train`, as the authors trained theirs in their own environment).
"""

from __future__ import annotations

COLUMNS = ("success", "coll21", "coll31", "timeout", "fb", "max_fb", "runtime_ms")

TABLE_1 = {
    "dwa": (38.5, 56.0, 75.8, 5.5, 4.0, 170, 47.1),
    "dwa-nar": (71.1, 20.4, 44.3, 8.5, 1.7, 154, 42.6),
    "gcbc-nar": (40.3, 59.4, 84.0, 0.3, 0.0, 104, 15.2),
    "gcbc-niar": (47.7, 51.1, 80.6, 1.1, 0.0, 102, 9.0),
    "cql": (15.0, 70.7, 87.8, 14.4, 51.7, 211, 2.0),
    "td3": (78.1, 21.3, 45.1, 0.6, 2.8, 163, 2.4),
    "td3-bc": (26.1, 70.0, 88.2, 0.4, 19.8, 218, 1.9),
    "cem-hybrid": (91.2, 8.6, 32.1, 0.0, 0.7, 136, 35.5),
    "mppi-nar": (89.4, 10.4, 39.5, 0.2, 0.9, 144, 15.8),
    "cem-nar": (89.2, 10.7, 39.5, 0.1, 0.2, 126, 41.0),
    "cem-niar": (91.8, 7.5, 26.2, 0.7, 0.5, 152, 19.1),
    "cem-hybrid-l": (87.0, 11.4, 37.5, 1.7, 7.4, 200, 35.1),
    "cem-hybrid-st": (90.6, 9.3, 34.1, 0.2, 0.5, 143, 35.1),
    "mppi-niar": (92.7, 7.1, 28.3, 0.2, 1.3, 163, 9.4),
    "mppi-nar-st": (82.9, 17.1, 50.5, 0.1, 0.7, 148, 15.6),
    "mppi-nar-nsi": (88.5, 11.3, 39.7, 0.2, 1.3, 157, 15.3),
}


def row(planner: str) -> dict[str, float] | None:
    """The paper's numbers for a twin planner name, or None where the paper has no such row."""
    values = TABLE_1.get(planner)
    return None if values is None else dict(zip(COLUMNS, values))
