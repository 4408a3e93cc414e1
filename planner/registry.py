"""Planners and people predictors by name: what scenario files name (`planner.name`,
`planner.params.predictor`) and how the twin builds and checks them.

Modules register their classes with the `register` / `register_predictor` decorators. Lookups
import the built-in modules first, so `make_predictor("nar", ...)` works whatever was imported
before: for a planner, only the module that registers that name (`planner.builtin.load`), so that
a `dwa` run does not pay for torch; for a predictor, `planner.predict` and `planner.learned`; all
of them to list the names. Nothing is imported until a name is looked up, so importing this module
stays cheap (no torch for tools that only read scenarios). Import order: api <- registry <- every
planner module <- builtin; api imports nothing of the package.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
from collections.abc import Callable, Iterator
from typing import Any

from planner.api import ParameterError, Planner, PlannerContext

PlannerFactory = Callable[..., Planner]


class Registry:
    """Factories by name, registered by a decorator, looked up with a message listing the valid names.

    Args:
        kind: "planner", "predictor": for messages.
        builtin: modules imported (once) before the first lookup; their decorators register the
            built-in names.
        loader: or a module with `load(name)` and `load_all()`, which import what registers one
            built-in name, or all of them.
    """

    def __init__(self, kind: str, builtin: tuple[str, ...] = (), loader: str | None = None) -> None:
        self.kind = kind
        self._builtin = builtin
        self._loader = loader
        self._loaded = False
        self._factories: dict[str, Callable[..., Any]] = {}

    def register(self, name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        """Decorator: register the decorated class or function as `name` (once)."""

        def decorate(factory: Callable[..., Any]) -> Callable[..., Any]:
            if name in self._factories:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._factories[name] = factory
            return factory

        return decorate

    @contextlib.contextmanager
    def registered(self, name: str, factory: Callable[..., Any]) -> Iterator[Callable[..., Any]]:
        """Context: `factory` registered as `name` inside the body only (for tests' stand-ins)."""
        self._load()
        self.register(name)(factory)
        try:
            yield factory
        finally:
            del self._factories[name]

    def names(self) -> list[str]:
        """The registered names, sorted."""
        self._load()
        return sorted(self._factories)

    def registered_names(self) -> list[str]:
        """The names registered so far, without loading the built-in modules (sorted)."""
        return sorted(self._factories)

    def get(self, name: str) -> Callable[..., Any]:
        """The factory registered as `name`; KeyError listing the registered names otherwise."""
        if self._loader is not None:  # also for a name registered already: a clash is found here
            importlib.import_module(self._loader).load(name)
        if name not in self._factories:
            self._load()
        try:
            return self._factories[name]
        except KeyError:
            raise KeyError(
                f"unknown {self.kind} {name!r}; registered {self.kind}s: {', '.join(self.names())}"
            ) from None

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True  # first: the modules' own decorators land here while they import
        try:
            for module in self._builtin:
                importlib.import_module(module)
            if self._loader is not None:
                importlib.import_module(self._loader).load_all()
        except BaseException:
            self._loaded = False
            raise


PLANNERS = Registry("planner", loader="planner.builtin")
PREDICTORS = Registry("predictor", ("planner.predict", "planner.learned"))


def register(name: str) -> Callable[[PlannerFactory], PlannerFactory]:
    """Class or function decorator: make a planner constructible by name from scenario files.

    The factory is called as `factory(context, **params)` and must reject unknown or bad params
    with `ParameterError` naming them (other exceptions are treated as bugs, not as bad input).
    """
    return PLANNERS.register(name)


def names() -> list[str]:
    """The registered planner names, sorted."""
    return PLANNERS.names()


def make(name: str, context: PlannerContext, **params: Any) -> Planner:
    """Build the planner registered as `name` with `params` (its own keyword arguments).

    An unknown name is a KeyError listing the registered ones; bad parameters a ParameterError.
    """
    factory = PLANNERS.get(name)
    # check the parameters against the factory's signature, so that a TypeError raised by a bug
    # inside the planner is not mistaken for a configuration error
    try:
        inspect.signature(factory).bind(context, **params)
    except TypeError as e:
        raise ParameterError(f"planner {name!r}: bad parameters {sorted(params)}: {e}") from None
    return factory(context, **params)


def check(name: str, context: PlannerContext, params: dict[str, Any]) -> None:
    """Raise what `make(name, context, **params)` would raise for bad input (KeyError for an unknown
    name, ParameterError with its key), without building the planner: for the built-in planners
    and presets from `planner.settings` alone, so that no planner module (and no torch) is
    imported; a planner registered elsewhere is built."""
    from planner import settings

    if name in settings.builtin_names():
        settings.check(name, params, context.history_dt_s)
    else:
        make(name, context, **params)


def register_predictor(name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: make a predictor constructible by name, as `factory(step_s, horizon_steps, **params)`."""
    return PREDICTORS.register(name)


def predictor_names() -> list[str]:
    """The registered predictor names, sorted."""
    return PREDICTORS.names()


def make_predictor(name: str, step_s: float, horizon_steps: int, **params: Any) -> Any:
    """Build the predictor registered as `name` for plans of `horizon_steps` steps of `step_s` s
    (a `planner.predict.Predictor`). An unknown name is a ParameterError (a planner parameter),
    listing the registered ones."""
    try:
        factory = PREDICTORS.get(name)
    except KeyError as e:
        raise ParameterError(e.args[0], unknown_name=True) from None
    return factory(step_s, horizon_steps, **params)
