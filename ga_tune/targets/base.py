"""The target interface: what ``ga-tune`` optimises, and how a package plugs a new one in.

A *target* is a black-box fitness. It is a picklable callable (it travels to worker processes and Dask workers)::

    fitness, metrics = target(params, seed)

``params`` is the decoded chromosome (``{gene name: float | int}``), ``seed`` an ``int``. It returns the fitness to
**maximise** (a finite float) and a dict of JSON-serialisable metrics (curves, rewards, anything worth keeping); it
may raise, return NaN or hang: the tuner records that evaluation as failed, with the reason, and goes on. Heavy
imports (torch, SB3, open3d) belong inside ``__call__``, never at module level, so that ``ga-tune`` starts fast.
A target may also define ``best_config(params) -> dict``: the YAML document written to ``best.yaml`` (rl-zoo3
hyperparameters for the RL targets); without it, ``best.yaml`` is ``{target name: params}``.

Targets are found by name through a :class:`TargetSpec`. The built-in ones (``ddpg_her``, ``aacher``, ``sb3``,
``python``) live in :mod:`ga_tune.targets`; another package adds one through the entry-point group
``ga_tune.targets``, whose object must be a :class:`TargetSpec`::

    # pyproject.toml of the providing package
    [project.entry-points."ga_tune.targets"]
    limo = "limo_py.ga_target:TARGET"

    # limo_py/ga_target.py
    from ga_tune.targets.base import TargetSpec
    from ga_tune.space import FloatGene, IntGene, SearchSpace

    def _add_arguments(parser):                        # target flags, shown by `ga-tune --target limo --help`
        parser.add_argument("--sequences", nargs="+", default=["01", "04"], help="KITTI sequences to tune on")

    def _default_space(**options):                     # the genes searched unless --space FILE is given
        return SearchSpace([FloatGene("delta", 0.0, 1.0, 0.001), IntGene("near", 0, 999), ...])

    def _make(*, sequences):                          # one keyword per flag added above (argparse dest names)
        return LimoFitness(sequences=sequences)        # a picklable callable (params, seed) -> (fitness, metrics)

    TARGET = TargetSpec(name="limo", summary="LIMO odometry: 1 / translation error",
                        make=_make, add_arguments=_add_arguments, default_space=_default_space)

The tuner loads an entry point only when its name is asked for, so a broken or missing extra never breaks the
other targets. ``ga_tune`` never imports the providing package itself.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from ga_tune.errors import ConfigError

if TYPE_CHECKING:
    from ga_tune.space import SearchSpace

#: one candidate's gene values: numbers, or a categorical gene's YAML scalar (``relu``, ``true``, ``null``)
Params = Mapping[str, Any]


@runtime_checkable
class Target(Protocol):
    """A black-box fitness: ``(params, seed) -> (fitness to maximise, metrics)``. Must be picklable."""

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]: ...


@dataclass(frozen=True)
class TargetSpec:
    """How the registry and the CLI know a target.

    :param name: the ``--target`` name
    :param summary: one line for ``ga-tune --help``
    :param make: factory ``make(**options) -> Target``; ``options`` has one keyword per flag that
        ``add_arguments`` declared (argparse ``dest`` names, values as parsed or as read from the YAML config)
    :param add_arguments: adds the target's own flags to the argparse argument group it is given (give every flag
        a default and a help text); ``None`` when it has none
    :param default_space: ``default_space(**options) -> SearchSpace``, the genes searched unless the user passes
        ``--space FILE``; ``None`` makes ``--space`` required
    :param check_space: ``check_space(space, **options)`` raises a :class:`~ga_tune.errors.ConfigError` for a search
        space the target cannot use, before any evaluation: a misspelt gene would otherwise leave its hyperparameter
        at the default, unnoticed (see :func:`require_known_genes`); ``None`` accepts any space
    :param preload: modules the local worker server imports once, so that each isolated evaluation does not pay
        for importing them again (e.g. ``("torch", "stable_baselines3")``); missing ones are skipped
    """

    name: str
    summary: str
    make: Callable[..., Target]
    add_arguments: Callable[[Any], None] | None = None
    default_space: Callable[..., SearchSpace] | None = None
    check_space: Callable[..., None] | None = None
    preload: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"target name={self.name!r} must be a Python identifier (e.g. 'limo')")
        if not callable(self.make):
            raise ValueError(f"TargetSpec {self.name!r}: make={self.make!r} must be callable")

    def option_parser(self) -> argparse.ArgumentParser:
        """A parser holding only this target's flags (used as a parent of the CLI parser)."""
        parser = argparse.ArgumentParser(add_help=False)
        if self.add_arguments is not None:
            group = parser.add_argument_group(f"target {self.name!r} options")
            self.add_arguments(group)
        return parser

    def option_defaults(self) -> dict[str, Any]:
        """``{dest: default}`` for every flag of this target."""
        return {a.dest: a.default for a in self.option_parser()._actions if a.dest != argparse.SUPPRESS}


def require_known_genes(space: SearchSpace, known: Collection[str], target: str) -> None:
    """Raise a :class:`~ga_tune.errors.ConfigError` naming every gene of ``space`` that is not in ``known``."""
    unknown = [name for name in space.names if name not in known]
    if unknown:
        raise ConfigError(
            f"genes {unknown} are not hyperparameters of target {target!r}; name the genes of --space after its "
            f"hyperparameters: {', '.join(known)}"
        )
