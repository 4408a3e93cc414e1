"""Where a result came from: the checkout's git revision and the versions of the libraries that made it.

One source for the run log's metadata (`twin.recording`) and the regression goldens (`twin.regress`).
Versions are read from the installed distributions' metadata, so nothing is imported (torch stays
unloaded in a run that does not use it).
"""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent

# key in the result -> distribution name
DISTRIBUTIONS = {
    "mujoco": "mujoco",
    "dm_control": "dm-control",
    "numpy": "numpy",
    "torch": "torch",
    "numba": "numba",
    "mcap": "mcap",
    "mcap_ros2": "mcap-ros2-support",
}


def versions() -> dict[str, str]:
    """Python's version and each of DISTRIBUTIONS' ("unknown" when not installed)."""
    out = {"python": platform.python_version()}
    for key, dist in DISTRIBUTIONS.items():
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = "unknown"
    return out


def git_revision(repo: Path = REPO) -> str:
    """The checkout's commit, with `-dirty` when tracked files changed; "unknown" when `repo` is not
    the top of a checkout (an installed copy must not report an unrelated enclosing repository), or
    git is missing or fails."""
    if not (repo / ".git").exists():  # a folder, or a file in a git worktree
        return "unknown"
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=repo,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty else "") if head else "unknown"


def provenance(repo: Path = REPO) -> dict[str, Any]:
    """{"git_revision": str, "versions": {name: version}}: what the log and the goldens record."""
    return {"git_revision": git_revision(repo), "versions": versions()}
