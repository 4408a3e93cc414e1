"""Physics regression: run a scenario suite and compare each run with its stored golden result.

MuJoCo promises bit-identical results only within one version on one CPU architecture (and
AVX-512 alone changes results), so results are grouped by a fingerprint of what produced them
(`fingerprint()`), and a golden file holds one entry per fingerprint class that has been blessed:
- exact lane (this machine's fingerprint equals one class's): the hash of the whole physics state
  stream must equal that class's; on a mismatch the report names the first step and field that differ.
- tolerance lane (no class matches): trajectories, commands, people and metrics are compared with
  the documented TOLERANCES below against the closest class (the fewest differing fingerprint
  entries; of equally close ones the first blessed), and the report says which lane ran and why.
`--bless` adds this machine's class, or replaces its own, and keeps every other class, so each
CI machine class that has been blessed once runs the exact lane from then on.

An entry holds the robot pose and the applied command at every control step, people positions at
a few instants, the metrics, the SHA-256 of every control step's `mj_getState(mjSTATE_INTEGRATION)`
(which includes mocap poses, controls and warm starts), the scenario's SHA-256, and provenance.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from twin import outputs, provenance
from twin import scenario as scenario_mod
from twin.episode import Episode, StepView

GOLDEN_FORMAT = 2  # 1 held a single class at the top level (read, and upgraded by --bless)
PEOPLE_EVERY_S = 5.0  # people positions are stored at t = 0, 5, 10, ... s
# CPU features that change floating-point results: MuJoCo's, numpy's, MKL's and OpenBLAS's runtime
# dispatch pick kernels by them. Not only avx512f: two AVX-512 machines that differ in its extensions
# (numpy's AVX512_ICL targets need vbmi2, bitalg, vpopcntdq...) round differently, so every
# vector/FP extension counts (prefixes; exact names for the rest).
FP_FLAG_PREFIXES = ("avx", "amx", "sse4", "fma", "f16c", "asimd", "sve", "neon")
FP_FLAGS = ("fphp",)

# Tolerance lane: what another CPU or library build may change without it being a regression.
# Position and heading drift compound over a run, so they get centimetres, not micrometres; the
# people are a replay (no physics), so their positions must agree to rounding.
TOLERANCES = {
    "pose_m": 0.05,
    "yaw_rad": 0.05,
    "command": 0.05,  # m/s and rad/s
    "people_m": 1e-6,
    "metric_abs": 0.1,  # s and m: times to goal, path lengths, distances
}


class GoldenError(ValueError):
    """A golden file is missing, unreadable or of another format."""


def fingerprint() -> dict[str, Any]:
    """What determines bit-exact results here: library versions, Python, platform, FP-relevant CPU flags."""
    try:
        flags = fp_flags(Path("/proc/cpuinfo").read_text())
    except OSError:
        flags = []
    v = provenance.versions()
    return {
        "mujoco": v["mujoco"],
        "numpy": v["numpy"],
        "torch": v["torch"].split("+")[0],  # +cpu, +cu121: same kernels
        "numba": v["numba"],  # the NAR rollout's route: numba's LLVM compiles it for this CPU
        "python": v["python"],
        "machine": platform.machine(),
        "system": platform.system(),
        "cpu_fp_flags": flags,
    }


def fp_flags(cpuinfo: str) -> list[str]:
    """The floating-point-relevant CPU flags (FP_FLAG_PREFIXES, FP_FLAGS) of the first CPU in a
    /proc/cpuinfo text (`flags` on x86, `Features` on ARM), sorted."""
    for line in cpuinfo.splitlines():
        if line.startswith(("flags", "Features")):
            have = set(line.split(":", 1)[1].split())
            return sorted(f for f in have if f.startswith(FP_FLAG_PREFIXES) or f in FP_FLAGS)
    return []


class _Trace:
    """Step observer collecting what a golden holds."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self._state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
        self._hash = hashlib.sha256()
        self.columns: dict[str, list[float]] = {k: [] for k in ("t_s", "x", "y", "yaw", "v_cmd", "w_cmd")}
        self.people: list[dict[str, Any]] = []

    def __call__(self, view: StepView) -> None:
        mujoco.mj_getState(view.world.model, view.world.data, self._state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self._hash.update(self._state.tobytes())
        pose = view.observation.pose_world
        for key, value in zip(
            self.columns, (view.t_s, pose[0], pose[1], pose[2], view.command.v_mps, view.command.w_radps)
        ):
            self.columns[key].append(float(value))
        if abs(view.t_s / PEOPLE_EVERY_S - round(view.t_s / PEOPLE_EVERY_S)) < 1e-9:
            on = view.people_visible
            self.people.append(
                {"t_s": float(view.t_s), "ids": view.people_ids[on].tolist(), "xy": view.people_xy[on].tolist()}
            )

    @property
    def state_sha256(self) -> str:
        return self._hash.hexdigest()


def run(path: Path, data_dir: Path | None) -> dict[str, Any]:
    """Run one regression scenario; returns the result as a golden entry holds it (without provenance)."""
    sc, resolved = scenario_mod.load(path)
    ep = Episode.build(sc, resolved, data_dir)
    trace = _Trace(ep.world.model)
    result = ep.run(step_observers=(trace,))
    return {
        "scenario": sc.name,
        "scenario_sha256": sc.sha256(),
        "fingerprint": fingerprint(),
        "trace": trace.columns,
        "people": trace.people,
        "metrics": result.metrics,
        "state_sha256": trace.state_sha256,
    }


def with_class(
    golden: dict[str, Any] | None, result: dict[str, Any], stamp: dict[str, Any] | None = None
) -> dict[str, Any]:
    """`golden` (None: a new one) with `result` as the entry of its fingerprint class: that class's
    entry replaced in place, or a new class appended; every other class kept as it was. `stamp`
    becomes the entry's provenance."""
    entry = {k: v for k, v in result.items() if k != "scenario"}
    if stamp is not None:
        entry["provenance"] = stamp
    classes = [] if golden is None else list(golden["classes"])
    same = [i for i, c in enumerate(classes) if c["fingerprint"] == entry["fingerprint"]]
    if same:
        classes[same[0]] = entry
    else:
        classes.append(entry)
    return {"format": GOLDEN_FORMAT, "scenario": result["scenario"], "classes": classes}


def bless(
    result: dict[str, Any], golden_path: Path, repo: Path, origin: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Add `result` to the golden as its machine's class, with provenance (`origin`, else the
    checkout's now); refuses a run that ended in an error, and a golden file that exists but cannot
    be read (its classes would be lost)."""
    m = result["metrics"]
    if m.get("error") is not None or m.get("termination") == "physics_error":
        raise GoldenError(f"{result['scenario']}: refusing to bless a run that ended in an error: {m.get('error')}")
    existing = load_golden(golden_path) if golden_path.exists() else None
    origin = origin if origin is not None else provenance.provenance(repo)
    stamp = {
        "fingerprint": result["fingerprint"],
        "git": origin["git_revision"],
        "versions": origin["versions"],
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    golden = with_class(existing, result, stamp)
    outputs.write_json(golden_path, golden)
    return golden


def upgrade(golden: dict[str, Any]) -> dict[str, Any]:
    """A format-1 golden (one class, its fields at the top level) in format 2, every value kept."""
    entry = {k: v for k, v in golden.items() if k not in ("format", "scenario")}
    return {"format": GOLDEN_FORMAT, "scenario": golden["scenario"], "classes": [entry]}


def load_golden(path: Path) -> dict[str, Any]:
    try:
        golden = json.loads(path.read_text())
    except FileNotFoundError:
        raise GoldenError(f"{path}: no golden result; create it with `twin regress --bless`") from None
    except json.JSONDecodeError as e:
        raise GoldenError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None
    if isinstance(golden, dict) and golden.get("format") == 1:
        golden = upgrade(golden)
    if not isinstance(golden, dict) or golden.get("format") != GOLDEN_FORMAT:
        found = golden.get("format") if isinstance(golden, dict) else None
        raise GoldenError(f"{path}: golden format {found!r}, expected {GOLDEN_FORMAT}; re-bless it")
    if not golden.get("classes") or not all(isinstance(c, dict) and "fingerprint" in c for c in golden["classes"]):
        raise GoldenError(f"{path}: no fingerprint classes; re-bless it")
    return golden


def select(golden: dict[str, Any], fp: dict[str, Any]) -> tuple[dict[str, Any], str, str]:
    """(entry, lane, why): the class whose fingerprint equals `fp` (exact lane), else the closest one
    (tolerance lane): the fewest differing fingerprint entries, the first blessed among equals."""
    classes = golden["classes"]
    n = len(classes)
    for i, entry in enumerate(classes):
        if entry["fingerprint"] == fp:
            return entry, "exact", (f"fingerprint matches blessed class {i + 1} of {n}: results must be bit-identical")

    def differing(entry: dict[str, Any]) -> list[str]:
        g = entry["fingerprint"]
        return sorted(k for k in set(g) | set(fp) if g.get(k) != fp.get(k))

    best = min(range(n), key=lambda i: len(differing(classes[i])))  # min keeps the first of equals
    entry = classes[best]
    why = (
        f"fingerprint matches none of the {n} blessed class{'es' if n > 1 else ''}; compared with class "
        f"{best + 1}, the closest, which differs in ("
        + ", ".join(f"{k}: {entry['fingerprint'].get(k)} -> {fp.get(k)}" for k in differing(entry))
        + ")"
    )
    return entry, "tolerance", why


@dataclass(frozen=True)
class Comparison:
    scenario: str
    lane: str  # "exact" or "tolerance"
    why: str  # why this lane ran
    problems: tuple[str, ...]  # empty: passed

    @property
    def passed(self) -> bool:
        return not self.problems


def compare(golden: dict[str, Any], new: dict[str, Any]) -> Comparison:
    """Compare a new run with the golden class its fingerprint selects (see `select`)."""
    name = golden.get("scenario", "?")
    entry, lane, why = select(golden, new["fingerprint"])
    problems: list[str] = []
    if entry.get("scenario_sha256") != new.get("scenario_sha256"):
        problems.append(
            f"{name}: the scenario file changed since the golden was blessed "
            "(scenario_sha256 differs); re-bless if the change is intended"
        )
    if lane == "exact":
        if entry["state_sha256"] != new["state_sha256"]:
            problems.append(f"{name}: physics state stream hash differs")
            problems += _first_difference(name, entry, new, exact=True)
        problems += _compare_metrics(name, entry["metrics"], new["metrics"], exact=True)
    else:
        problems += _first_difference(name, entry, new, exact=False)
        problems += _compare_metrics(name, entry["metrics"], new["metrics"], exact=False)
    return Comparison(name, lane, why, tuple(dict.fromkeys(problems)))


def _first_difference(name: str, golden: dict[str, Any], new: dict[str, Any], exact: bool) -> list[str]:
    """The first control step and field where the trajectories differ beyond tolerance."""
    gt, nt = golden["trace"], new["trace"]
    if set(gt) != set(nt):
        return [f"{name}: trace fields differ: missing {sorted(set(gt) - set(nt))}, extra {sorted(set(nt) - set(gt))}"]
    if len(gt["t_s"]) != len(nt["t_s"]):
        return [
            f"{name}: {len(nt['t_s'])} control steps, golden has {len(gt['t_s'])} "
            f"(ended at {nt['t_s'][-1] if nt['t_s'] else None} s vs {gt['t_s'][-1] if gt['t_s'] else None} s)"
        ]
    tol = {
        "t_s": 1e-9,
        "x": TOLERANCES["pose_m"],
        "y": TOLERANCES["pose_m"],
        "yaw": TOLERANCES["yaw_rad"],
        "v_cmd": TOLERANCES["command"],
        "w_cmd": TOLERANCES["command"],
    }
    for step in range(len(gt["t_s"])):
        for key in gt:
            a, b = gt[key][step], nt[key][step]
            allowed = 0.0 if exact else tol[key]
            d = _angle_diff(a, b) if key == "yaw" else abs(a - b)
            if not math.isfinite(b) or not d <= allowed:
                return [
                    f"{name}: step {step} (t = {gt['t_s'][step]:.3f} s) field {key}: golden {a!r}, new {b!r}, "
                    f"difference {d!r} > tolerance {allowed!r}"
                ]
    for g, n in zip(golden["people"], new["people"]):
        if g["t_s"] != n["t_s"] or g["ids"] != n["ids"]:
            return [f"{name}: people at t = {g['t_s']} s: golden ids {g['ids']}, new {n['ids']} at t = {n['t_s']} s"]
        if g["xy"]:
            d = float(np.max(np.abs(np.array(g["xy"]) - np.array(n["xy"]))))
            allowed = 0.0 if exact else TOLERANCES["people_m"]
            if not d <= allowed:
                return [f"{name}: people positions at t = {g['t_s']} s differ by {d!r} > tolerance {allowed!r}"]
    if len(golden["people"]) != len(new["people"]):
        return [f"{name}: {len(new['people'])} people snapshots, golden has {len(golden['people'])}"]
    return []


def _compare_metrics(name: str, golden: dict[str, Any], new: dict[str, Any], exact: bool) -> list[str]:
    problems = []
    missing, extra = sorted(set(golden) - set(new)), sorted(set(new) - set(golden))
    if missing or extra:
        problems.append(f"{name}: metrics fields differ: missing {missing}, extra {extra}")
    for key in sorted(set(golden) & set(new)):
        a, b = golden[key], new[key]
        if isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
            allowed = 0.0 if exact else TOLERANCES["metric_abs"]
            if not abs(a - b) <= allowed:  # NaN fails here too
                problems.append(f"{name}: metric {key}: golden {a!r}, new {b!r}, tolerance {allowed!r}")
        elif a != b:
            problems.append(f"{name}: metric {key}: golden {a!r}, new {b!r} (must be equal)")
    return problems


def _angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


def run_suite(
    suite_dir: Path, golden_dir: Path, data_dir: Path | None, bless_goldens: bool, repo: Path, say=print
) -> int:
    """Run (or bless) every scenario in `suite_dir`; a failing scenario never stops the rest.

    Returns the exit status: 0 when every scenario passed (or was blessed), 1 otherwise.
    """
    files = sorted(suite_dir.glob("*.yaml"))
    if not files:
        say(f"error: no scenario files (*.yaml) in {suite_dir}")
        return 1
    failed = 0
    # the checkout as it was before the first golden is written: each written golden dirties the tree
    origin = provenance.provenance(repo) if bless_goldens else None
    for path in files:
        try:
            sc, _ = scenario_mod.load(path)
            if sc.people is not None and sc.people.dataset is not None and data_dir is None:
                say(f"SKIP {path.stem}: replays {sc.people.dataset}; no data directory (--data-dir or TWIN_DATA)")
                continue
            result = run(path, data_dir)
            golden_path = golden_dir / f"{sc.name}.json"
            if bless_goldens:
                classes = [c["fingerprint"] for c in bless(result, golden_path, repo, origin)["classes"]]
                say(
                    f"BLESSED {sc.name} -> {golden_path} (this machine's fingerprint class: "
                    f"{classes.index(result['fingerprint']) + 1} of {len(classes)})"
                )
                continue
            comparison = compare(load_golden(golden_path), result)
        except (ValueError, OSError) as e:  # bad scenario, data, golden, or a refused bless
            failed += 1
            say(f"FAIL {path.stem}: {e}")
            continue
        if comparison.passed:
            say(f"PASS {comparison.scenario} [{comparison.lane} lane: {comparison.why}]")
        else:
            failed += 1
            say(f"FAIL {comparison.scenario} [{comparison.lane} lane: {comparison.why}]")
            for problem in comparison.problems:
                say(f"  {problem}")
    done = "blessed or skipped" if bless_goldens else "passed or skipped"
    say(f"{len(files) - failed} of {len(files)} scenarios {done}" + (f", {failed} failed" if failed else ""))
    return 1 if failed else 0
