"""Where the built-in planners live, and the paper's learned planners (and the twin's tuned ones) as
presets (`settings.PRESETS`): an existing planner class with some parameters preset.

`planner.registry` asks this module for a name (`load`): only the module that registers it is
imported (and for a preset, its base planner's module), so a run of `dwa` never imports torch;
listing every name (`load_all`) imports them all.

| preset | planner | predictor | critics beyond the base planner's defaults |
|---|---|---|---|
| mppi-nar | mppi | nar (best response) | imitation (phi3) and social (phi4, weight 10) required, goal weight 3 |
| mppi-niar | mppi | niar | imitation (phi3) required (NIAR people do not respond: no phi4) |
| cem-nar | cem | nar | imitation and social (weight 10) required, goal weight 3 |
| cem-niar | cem | niar | imitation required |
| cem-hybrid | cem | hybrid (NIAR people, NAR judges the plan) | imitation required, goal weight 3 (tuning c10, t5) |
| cem-hybrid-l | cem, space latent | hybrid (the robot's NIAR noise is the decision variable) | imitation required |
| dwa-nar | dwa-pred | nar | (DWA's own scoring) |
| gcbc-nar | gcbc | nar | (no search) |
| gcbc-niar | gcbc | niar | (no search) |
| mppi-tuned | mppi | constant velocity | (the twin's: 20 people planned with, not the paper's 5) |
| mppi-niar-tuned | mppi | niar reading the tracked velocity (weights/niar_v.pt) | imitation off; 10 people |
| td3, td3-bc, cql | policy | (none: the shipped RL policy weights/<name>.pt) | (no search) |

A scenario's own parameters override the preset's; mappings (`critics`, `predictor_params`, ...)
are merged key by key (`settings.merge`), so `critics: {social: {weight: 2}}` keeps the preset's
`enabled: true`. "required" means `enabled: true`: a predictor without the capability is an
error, not a silent omission. A preset's planner carries the preset's name (in messages, logs and
PlanInfo).
"""

from __future__ import annotations

import importlib
from typing import Any

from planner.api import PlannerContext
from planner.registry import PLANNERS, register
from planner.settings import PRESETS, merge

__all__ = ["MODULES", "PRESETS", "load", "load_all", "merge"]

# planner name -> the module whose `@register` makes it (tests/planner/test_api.py checks the table)
MODULES = {
    "cem": "planner.cem",
    "constant": "planner.scripted",
    "dwa": "planner.dwa",
    "dwa-pred": "planner.dwa_pred",
    "gcbc": "planner.gcbc",
    "mppi": "planner.mppi",
    "policy": "planner.policy",
}


_registered: set[str] = set()  # the presets this module has registered


def load(name: str) -> None:
    """Register the built-in planner or preset `name` (nothing for another name). A name someone else
    registered first is a ValueError "registered twice", as the decorator's."""
    base = PRESETS[name][0] if name in PRESETS else name
    if base in MODULES:
        importlib.import_module(MODULES[base])
    if name in PRESETS and name not in _registered:
        _register_preset(name, *PRESETS[name])
        _registered.add(name)


def load_all() -> None:
    """Register every built-in planner and preset."""
    for name in [*MODULES, *PRESETS]:
        load(name)


def _register_preset(name: str, base_name: str, preset: dict[str, Any]) -> None:
    base = PLANNERS.get(base_name)
    # a subclass only to carry the name: construction, parameters and behaviour are the base's
    cls = type(
        base.__name__,
        (base,),
        {
            "name": name,
            "__module__": __name__,
            "__doc__": f"`{base_name}` preset {preset}; parameters as `{base_name}`.",
        },
    )

    def factory(context: PlannerContext, **params: Any) -> Any:
        return cls(context, **merge(preset, params))

    factory.__doc__ = cls.__doc__
    register(name)(factory)
