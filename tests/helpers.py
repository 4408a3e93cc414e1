"""Small helpers shared by tests: scenario files written on the fly, the data directory."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def data_dir() -> Path | None:
    """The ETH/UCY directory: $TWIN_DATA, else the repository's ../shared/datasets/eth_ucy."""
    env = os.environ.get("TWIN_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "datasets" / "eth_ucy")
    for c in candidates:
        if (c / "univ").is_dir():
            return c.resolve()
    return None


def require_data_dir() -> Path:
    d = data_dir()
    if d is None:
        pytest.skip("ETH/UCY data directory not found (set TWIN_DATA or provide ../shared/datasets/eth_ucy)")
    return d


LEARNED_WEIGHTS = (REPO / "planner" / "weights" / "nar.pt", REPO / "planner" / "weights" / "niar.pt")


def uses_learned_models(planner_name: str) -> bool:
    """True for the planners that load planner/weights (the presets with a learned predictor, and gcbc)."""
    from planner.settings import PRESETS

    return "predictor" in PRESETS.get(planner_name, ("", {}))[1] or planner_name == "gcbc"


def require_learned_weights() -> None:
    """Skip while the shipped NAR/NIAR weights are not in planner/weights/ (`twin train nar|niar`)."""
    missing = [p.name for p in LEARNED_WEIGHTS if not p.is_file()]
    if missing:
        pytest.skip(f"planner/weights/{' and '.join(missing)} not there yet (train with `twin train nar|niar`)")


def write_scenario(tmp_path: Path, body: str, name: str = "t") -> Path:
    """Write a scenario file (YAML text, dedented) into tmp_path and return its path."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(textwrap.dedent(body))
    return path


def write_people(tmp_path: Path, rows: list[tuple[int, int, float, float]], name: str = "people.txt") -> Path:
    """Write an ETH/UCY-format file (frame, ped, x, y) next to the scenarios in tmp_path."""
    path = tmp_path / name
    path.write_text("".join(f"{f:.1f}\t{p:.1f}\t{x:.2f}\t{y:.2f}\n" for f, p, x, y in rows))
    return path
