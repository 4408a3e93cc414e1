"""Start-up: a whole `twin run` process that simulates one control step of a UNIV window.

Prints one JSON object. The scenarios are the shipped UNIV ones (`scenarios/univ_students003.yaml`
with DWA, `univ_students003_mppi.yaml` with MPPI) cut to one control step (timeout 0.1 s), run
through the CLI as a user runs them (`--no-log --no-progress`; the log's cost is
benchmarks/recording.py's). The time is the process's wall clock from exec to exit, an upper bound
of "start to the first simulated step" (it also writes metrics.json). Beside it, in the same run,
interleaved: a bare interpreter that imports numpy and mujoco and steps the same kind of model
once, the floor any start-up pays. Medians over REPEATS. Needs TWIN_DATA.
Run: `TWIN_DATA=... .venv/bin/python benchmarks/startup.py`.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from twin import regress  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
REPEATS = 7
SCENES = {"dwa": "univ_students003.yaml", "mppi": "univ_students003_mppi.yaml"}
BARE = "import numpy, mujoco\nm = mujoco.MjModel.from_xml_string('<mujoco/>')\nmujoco.mj_step(m, mujoco.MjData(m))"


def _one_step(name: str, folder: Path) -> Path:
    """The scenario with a 0.1 s timeout (its people come from the data directory, not beside it)."""
    text = (REPO / "scenarios" / name).read_text()
    lines = [("timeout_s: 0.1" if line.startswith("timeout_s:") else line) for line in text.splitlines()]
    out = folder / name
    out.write_text("\n".join(lines) + "\n")
    return out


def _timed(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    data = os.environ.get("TWIN_DATA")
    if not data:
        sys.exit("benchmarks/startup.py needs TWIN_DATA (the ETH/UCY directory)")
    times: dict[str, list[float]] = {"bare": [], **{k: [] for k in SCENES}}
    with tempfile.TemporaryDirectory() as tmp:
        files = {k: _one_step(v, Path(tmp)) for k, v in SCENES.items()}
        for _ in range(REPEATS):  # interleaved: load drift hits every measure
            times["bare"].append(_timed([sys.executable, "-c", BARE]))
            for key, path in files.items():
                argv = [sys.executable, "-m", "twin.cli", "run", str(path), "--no-log", "--no-progress"]
                times[key].append(_timed([*argv, "--data-dir", data, "--out", str(Path(tmp) / key)]))
    med = {k: statistics.median(v) for k, v in times.items()}
    out: dict[str, object] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_fp_flags": regress.fingerprint()["cpu_fp_flags"],
        "repeats": REPEATS,
        "bare_import_and_step_s": med["bare"],
    }
    for key in SCENES:
        out[f"{key}_one_step_run_s"] = med[key]
        out[f"{key}_over_bare_ratio"] = med[key] / med["bare"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
