"""The target registry: built-in targets by module path, external ones through the ``ga_tune.targets`` entry points.

Nothing is imported until a name is asked for: ``get_target("ddpg_her")`` loads the entry point of that name only
(``sb3_aacher.ga_targets.ddpg_her``), and ``get_target("limo")`` only ``limo_py.ga_target``. The one built-in target
is ``python`` (any importable function); the RL targets ``ddpg_her``, ``aacher`` and ``sb3`` come from sb3-aacher's
entry points, so ``ga_tune`` imports nothing of the packages it tunes.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from ga_tune.errors import ConfigError
from ga_tune.targets.base import Params, Target, TargetSpec

ENTRY_POINT_GROUP = "ga_tune.targets"

#: name -> "module:attribute" of a TargetSpec
BUILTIN_TARGETS = {"python": "ga_tune.targets.python:TARGET"}


def available_targets() -> dict[str, str]:
    """``{name: "module:attribute"}`` of every known target, built-in first; loads none of them."""
    found = dict(BUILTIN_TARGETS)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(entry.name, entry.value)
    return found


def get_target(name: str) -> TargetSpec:
    """Load the :class:`TargetSpec` called ``name``, or raise a :class:`ConfigError` that lists the known ones."""
    known = available_targets()
    if name not in known:
        raise ConfigError(f"unknown target {name!r}; known targets: {', '.join(sorted(known))}")
    module_name, _, attribute = known[name].partition(":")
    try:
        spec = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as error:
        raise ConfigError(
            f"target {name!r} ({known[name]}) could not be loaded: {error}. Is the package that provides it installed "
            f"with its extras (e.g. pip install 'sb3-aacher[{name}]')?"
        ) from error
    if not isinstance(spec, TargetSpec):
        raise ConfigError(f"target {name!r}: {known[name]} is a {type(spec).__name__}, not a ga_tune TargetSpec")
    if spec.name != name:
        raise ConfigError(f"target {name!r}: {known[name]} is registered as {name!r} but its TargetSpec says {spec.name!r}")
    return spec


__all__ = ["BUILTIN_TARGETS", "ENTRY_POINT_GROUP", "Params", "Target", "TargetSpec", "available_targets", "get_target"]
