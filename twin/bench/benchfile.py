"""Bench files: which planners, with which parameters, over how much of the benchmark (YAML, validated).

    version: 1
    planners:
      - name: mppi
      - {name: mppi, params: {samples: 200}}
    split: test       # optional: test (the paper's 412 windows), tune, tune-dense or scenes
    reps: 10          # optional, like the command's flags; a flag given on the command line wins
    windows: all      # or a whole number: a seeded subset
    seed: 0
    tangible: false

Validated once at the edge as scenario files are (strict types, unknown keys refused, errors as
`file:line:column: field: message`), and every planner is constructed once with its parameters so that
a parameter it refuses is reported at its line before any episode runs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from twin import scenario as scenario_mod
from twin import yamlsrc
from twin.bench.windows import SPLITS


class BenchFileError(ValueError):
    """Problems in a bench file; each line is `file:line:column: field: message`."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("\n".join(problems))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


class PlannerEntry(_Model):
    name: str = Field(description="a registered planner (twin planners lists them)")
    params: dict[str, Any] = Field(default_factory=dict, description="the planner's own parameters")


class BenchFile(_Model):
    """A bench: planners with parameters, and the command's settings as defaults."""

    version: Literal[1] = Field(description="schema version of this file")
    planners: tuple[PlannerEntry, ...] = Field(min_length=1)
    split: Literal[tuple(SPLITS)] = Field(  # type: ignore[valid-type]
        "test", description="the paper's UNIV test windows, or the tuning windows (twin.bench.windows.SPLITS)"
    )
    reps: int = Field(10, ge=1, le=1000, description="repetitions: seeded picks of the replaced person")
    windows: int | str = Field("all", description="all, or a seeded subset of this many windows")
    seed: int = Field(0, ge=0, lt=2**63)
    tangible: bool = Field(False, description="people push the robot (the paper: intangible)")

    @field_validator("windows")
    @classmethod
    def _count(cls, value: int | str) -> int | str:
        if value != "all" and not (isinstance(value, int) and value >= 1):
            raise ValueError(f"must be 'all' or a whole number >= 1, got {value!r}")
        return value

    @model_validator(mode="after")
    def _distinct(self) -> BenchFile:
        seen = [(p.name, json.dumps(p.params, sort_keys=True)) for p in self.planners]
        if len(set(seen)) != len(seen):
            raise ValueError("two planners entries have the same name and parameters: their rows would be one")
        return self


def load(path: Path | str) -> BenchFile:
    """Read and validate a bench file; raises BenchFileError listing every problem with its place."""
    import planner.api as papi
    from planner import registry

    path = Path(path).resolve()
    try:
        doc = yamlsrc.load(path)
    except yamlsrc.YamlError as e:
        raise BenchFileError([str(e)]) from None
    if not isinstance(doc.value, dict):
        raise BenchFileError([f"{path}:1:1: the file must be a mapping of bench fields (version, planners, ...)"])
    try:
        bench = BenchFile.model_validate(doc.value)
    except ValidationError as e:
        # the scenario files' error wording, pointed at this file's own schema
        raise BenchFileError(
            [
                scenario_mod._describe(doc, err).replace("twin schema lists", "twin bench --schema lists")
                for err in e.errors()
            ]
        ) from None
    problems = []
    # the bench's episodes: the default limits and control period, the benchmark's 0.4 s history
    context = papi.PlannerContext(
        scenario_mod.Limits().robot_limits(), scenario_mod.Physics().control_period_s, scenario_mod.HISTORY_DT_S
    )
    for i, entry in enumerate(bench.planners):
        try:
            registry.check(entry.name, context, dict(entry.params))
        except KeyError as e:
            line, col = doc.where(("planners", i, "name"))
            problems.append(f"{path}:{line}:{col}: planners.{i}.name: {e.args[0]}")
        except papi.ParameterError as e:
            loc = ("planners", i, "params", *e.key)
            line, col = doc.where(loc)
            problems.append(f"{path}:{line}:{col}: {'.'.join(str(k) for k in loc)}: {e}")
    if problems:
        raise BenchFileError(problems)
    return bench


def json_schema() -> dict[str, Any]:
    """The JSON Schema of bench files."""
    return BenchFile.model_json_schema()
