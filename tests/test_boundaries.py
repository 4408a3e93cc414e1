"""The planner package stays simulator-free (ARCHITECTURE.md, Boundaries).

Every .py under planner/ is parsed (not imported, so a broken or slow module cannot hide a
violation) and every Import / ImportFrom node is resolved to the absolute module it names,
relative imports included; `importlib.import_module("x")` and `__import__("x")` with a literal
name count too. Two rules:

- nothing under planner/ imports mujoco, dm_control, twin, mcap, mcap_ros2 or imageio;
- planner/ imports only numpy, torch, the standard library and itself.

The checker is tested on synthetic sources first, so that a checker that can never fail does not
pass silently.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PLANNER = ROOT / "planner"
FORBIDDEN = frozenset({"mujoco", "dm_control", "twin", "mcap", "mcap_ros2", "imageio"})
# numba and its llvmlite: the compiler of the NAR rollout and of phi2 (planner/models/nar_kernel.py,
# planner/collision_kernel.py), no simulator
ALLOWED_THIRD_PARTY = frozenset({"numpy", "torch", "numba", "llvmlite", "planner"})


def imported_modules(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module name) for every import in `source`.

    Args:
        source: Python source text.
        module: the dotted name of the module the source belongs to (e.g. "planner.dwa"),
            needed to resolve relative imports.
        is_package: True for an __init__.py (its own name is then the package).

    `from . import x` may name a submodule or an attribute; both are reported as "package.x", so
    `from .. import twin` inside planner/ (which resolves outside the package) is caught too.
    """
    package = module.split(".") if is_package else module.split(".")[:-1]
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(package):
                    raise ValueError(f"{module}:{node.lineno}: relative import beyond the top-level package")
                base = package[: len(package) - (node.level - 1)]
                parts = base + (node.module.split(".") if node.module else [])
            else:
                parts = node.module.split(".")
            if parts:
                found.append((node.lineno, ".".join(parts)))
            # The imported names may be modules themselves (from x import y; from .. import twin).
            found.extend((node.lineno, ".".join(parts + [alias.name])) for alias in node.names if alias.name != "*")
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                found.append((node.lineno, node.args[0].value))
    return found


def violations(source: str, module: str, is_package: bool = False) -> list[str]:
    """Human-readable rule violations in one module's source (empty when it is clean)."""
    stdlib = sys.stdlib_module_names
    bad = []
    for line, name in imported_modules(source, module, is_package):
        top = name.split(".")[0]
        if top in FORBIDDEN:
            bad.append(f"{module}:{line}: imports {name} (planner/ must not depend on the simulator side)")
        elif top not in stdlib and top not in ALLOWED_THIRD_PARTY and top != "__future__":
            # A name found only via `from x import y` need not be a module; the module x is what counts.
            allowed = "numpy, torch, numba, stdlib, planner"
            bad.append(f"{module}:{line}: imports {name} (planner/ may import only {allowed})")
    return bad


def planner_modules() -> list[tuple[Path, str, bool]]:
    modules = []
    for path in sorted(PLANNER.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        is_package = rel.name == "__init__"
        parts = rel.parts[:-1] if is_package else rel.parts
        modules.append((path, ".".join(parts), is_package))
    return modules


# ---- the checker itself can fail ----


@pytest.mark.parametrize(
    ("source", "module", "is_package", "culprit"),
    [
        ("import mujoco\n", "planner.dwa", False, "mujoco"),
        ("import numpy as np, dm_control.mjcf\n", "planner.dwa", False, "dm_control.mjcf"),
        ("from twin.observe import observe\n", "planner.dwa", False, "twin.observe"),
        ("from mcap_ros2.writer import Writer\n", "planner.dwa", False, "mcap_ros2.writer"),
        ("def f():\n    import imageio.v3 as iio\n", "planner.models.gcbc", False, "imageio.v3"),
        ("from .. import twin\n", "planner.dwa", False, "twin"),  # resolves outside planner/
        ("from ...twin import names\n", "planner.models.nar", False, "twin.names"),
        ("from . import mcap\n", "planner", True, "planner.mcap"),  # harmless: a planner submodule
        ("import importlib\nm = importlib.import_module('mujoco')\n", "planner.dwa", False, "mujoco"),
        ("m = __import__('mcap')\n", "planner.dwa", False, "mcap"),
    ],
)
def test_checker_resolves_imports(source, module, is_package, culprit):
    assert culprit in [name for _, name in imported_modules(source, module, is_package)]


def test_checker_flags_forbidden_and_foreign_imports():
    lines = ["import os", "import numpy", "from planner.api import Command", "import mujoco", "from .. import twin"]
    source = "\n".join([*lines, "import scipy"])
    found = violations(source, "planner.dwa")
    assert len(found) == 3, found
    assert "planner.dwa:4: imports mujoco" in found[0]
    assert "planner.dwa:5: imports twin" in found[1]
    assert "planner.dwa:6: imports scipy" in found[2] and "only numpy, torch" in found[2]
    assert violations("from . import mcap\nfrom .api import Command\nimport torch\n", "planner", True) == []


def test_checker_rejects_relative_imports_beyond_the_top():
    with pytest.raises(ValueError, match="beyond the top-level package"):
        imported_modules("from .... import x\n", "planner.dwa")


# ---- the real package ----


def test_planner_package_is_found():
    modules = {name for _, name, _ in planner_modules()}
    assert {"planner", "planner.api", "planner.dwa", "planner.dynamics"} <= modules


def test_planner_imports_no_simulator_code():
    bad = []
    for path, module, is_package in planner_modules():
        bad.extend(violations(path.read_text(encoding="utf-8"), module, is_package))
    assert not bad, "planner/ boundary violated:\n" + "\n".join(bad)


# ---- the other half: what twin/ may use of planner/ ----

TWIN = ROOT / "twin"
# the api and the registry; and three stdlib/numpy leaves that both sides need one copy of: the
# ETH/UCY reader (the replay and the training windows read the files alike), atomic writes, and the
# learning agent's state (twin.gym observes what the RL planners read)
TWIN_MAY_IMPORT = frozenset(
    {"planner", "planner.api", "planner.registry", "planner.tracks", "planner.atomic", "planner.rlstate"}
)
# the composition roots of `twin train` and `twin eval-predictor` (ARCHITECTURE.md, Boundaries): the
# command line, and the RL trainers (twin.rl: they need the environment and the policy networks)
TRAINING_ROOTS = ("twin.cli", "twin.rl")


def planner_imports(source: str, module: str) -> list[tuple[int, str]]:
    """(line, name) of every planner module `source` imports; `from planner import x` counts as planner.x."""
    return [
        (line, name)
        for line, name in imported_modules(source, module)
        if name.split(".")[0] == "planner" and name != "planner"
    ]


def twin_violations(source: str, module: str) -> list[str]:
    root = any(module == r or module.startswith(r + ".") for r in TRAINING_ROOTS)
    allowed = TWIN_MAY_IMPORT | ({"planner.models"} if root else set())
    bad, lines = [], set()
    for line, name in planner_imports(source, module):
        # `from planner.api import Command` reports planner.api and planner.api.Command: one line, one report
        ok = any(name == a or name.startswith(a + ".") for a in allowed if a != "planner")
        if not ok and line not in lines:
            lines.add(line)
            bad.append(
                f"{module}:{line}: imports {name} "
                "(twin/ may use only planner.api, planner.registry, planner.tracks, planner.atomic and planner.rlstate)"
            )
    return bad


def test_twin_checker_can_fail():
    source = "from planner.api import Command\nfrom planner import registry\nfrom planner.mppi import MPPIPlanner\n"
    found = twin_violations(source, "twin.episode")
    assert len(found) == 1 and "twin.episode:3: imports planner.mppi" in found[0]
    training = "from planner.models import train\nfrom planner.learned import NARPredictor\n"
    assert twin_violations(training, "twin.episode") != [] and len(twin_violations(training, "twin.cli")) == 1
    assert len(twin_violations(training, "twin.rl.train")) == 1  # the RL trainers may use planner.models
    assert twin_violations("from planner import rlstate\n", "twin.gym") == []


def test_twin_uses_only_the_planner_api_and_registry():
    bad = []
    for path in sorted(TWIN.rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        bad.extend(twin_violations(path.read_text(encoding="utf-8"), module))
    assert not bad, "twin/ -> planner/ boundary violated:\n" + "\n".join(bad)
