"""The settings of one tuning run: validated once, written to ``config.yaml``, read back by ``ga-tune resume``."""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ga_tune.engine import MODES, PAPER
from ga_tune.errors import ConfigError, read_yaml
from ga_tune.executors import EXECUTORS
from ga_tune.space import ENCODINGS, PAPER_BITS

#: named settings that ``preset:`` (``--preset``) fills in under the ones given; ``paper`` is the dissertation's GA
PRESETS: dict[str, dict[str, Any]] = {
    # the authors' code breeds each iteration's children from one population: steady-state-sync
    "paper": {"encoding": "clip", "bits": PAPER_BITS, **PAPER, "mode": "steady-state-sync", "generations": 30},
}


class _Unset:
    """The default of the settings a preset can fill in: tells "not given" apart from a value equal to the default."""

    def __repr__(self) -> str:
        return "unset"


UNSET: Any = _Unset()

#: the values of the preset-able settings when neither they nor a preset are given
DEFAULTS: dict[str, Any] = {
    "encoding": None,
    "bits": None,
    "mode": "steady-state",
    "population": 20,
    "generations": 50,
    "pairs": 2,
    "elitism": 1,
    "pressure": 2.0,
    "swap": 0.5,
    "mutation_rate": None,
}


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass
class TuneConfig:
    """Everything a run needs, as ``config.yaml`` holds it (YAML keys = these field names).

    :param target: registered target name (``ddpg_her``, ``aacher``, ``sb3``, ``python``, or a plug-in)
    :param target_options: the target's own options (its flags, by argparse dest name)
    :param space: the search space as a mapping (see :mod:`ga_tune.space`); ``None``: the target's default
    :param preset: a name in :data:`PRESETS` whose settings fill in those not given (``paper``: the dissertation's GA);
        the settings it can fill in default to :data:`UNSET`, then to :data:`DEFAULTS`
    :param encoding: decode every gene ``uniform`` (each level an even share of the codes) or ``clip`` (the
        dissertation's); ``None``: as each gene says (``uniform`` unless its spec has ``encoding: clip``)
    :param bits: write every gene in this many bits (with ``clip``, 11 is the dissertation's encoding); ``None``: the
        fewest its encoding allows
    :param mode: ``steady-state`` (asynchronous: a child whenever a worker frees), ``steady-state-sync`` (the authors':
        each iteration's ``2 * pairs`` children bred from one population) or ``generational``
    :param population: population size
    :param generations: GA steps after the first population
    :param pairs: steady-state: parent pairs per iteration (2 children each); it sets the budget (``generations`` x
        ``2 * pairs`` children) and, in ``steady-state-sync``, how many children are bred from one population
    :param elitism: members kept per generational step
    :param pressure: selective pressure of linear rank selection, in [1, 2]
    :param swap: per-bit exchange probability of uniform crossover
    :param mutation_rate: per-bit flip probability; ``None``: 2 / chromosome bits (two flips per child on average),
        written as that number into ``config.yaml``
    :param seed: seed of the GA's random generator (and, through it, of every evaluation)
    :param seeds_per_eval: seeds per chromosome; the fitness is their mean
    :param reevaluate: evaluate a setting (decoded values) seen before again instead of serving its journalled result
    :param executor: ``serial``, ``process`` or ``dask``
    :param workers: evaluations run at once with every executor (and the size of a ``local`` Dask cluster); in
        ``steady-state`` also the GA's lag (see :mod:`ga_tune.engine`); ``None``: 1, or with a Dask scheduler address
        the cluster's total threads
    :param dask_address: Dask scheduler address, or ``local`` for a cluster on 127.0.0.1
    :param timeout: seconds per evaluation before it is killed and recorded as ``timeout``; ``None``: no limit
    """

    target: str
    target_options: dict[str, Any] = field(default_factory=dict)
    space: dict[str, Any] | None = None
    preset: str | None = None
    encoding: str | None = UNSET
    bits: int | None = UNSET
    mode: str = UNSET
    population: int = UNSET
    generations: int = UNSET
    pairs: int = UNSET
    elitism: int = UNSET
    pressure: float = UNSET
    swap: float = UNSET
    mutation_rate: float | None = UNSET
    seed: int = 0
    seeds_per_eval: int = 1
    reevaluate: bool = False
    executor: str = "process"
    workers: int | None = None
    dask_address: str | None = None
    timeout: float | None = None

    def __post_init__(self) -> None:
        if self.preset is not None and self.preset not in PRESETS:
            raise ConfigError(f"preset={self.preset!r} must be one of {', '.join(PRESETS)} or null")
        # Fill in what was not given, from the preset first: TuneConfig(preset="paper") is the paper's GA from Python too.
        for name, default in DEFAULTS.items():
            if getattr(self, name) is UNSET:
                setattr(self, name, PRESETS.get(self.preset or "", {}).get(name, default))
        checks = [
            (isinstance(self.target, str) and self.target, "target", "a target name"),
            (isinstance(self.target_options, dict), "target_options", "a mapping"),
            (self.space is None or isinstance(self.space, dict), "space", "a mapping of genes or null"),
            (self.encoding is None or self.encoding in ENCODINGS, "encoding", f"one of {', '.join(ENCODINGS)} or null"),
            (self.bits is None or (_is_int(self.bits) and 1 <= self.bits <= 62), "bits", "an integer in [1, 62] or null"),
            (self.mode in MODES, "mode", f"one of {', '.join(MODES)}"),
            (_is_int(self.population) and self.population >= 2, "population", "an integer >= 2"),
            (_is_int(self.generations) and self.generations >= 0, "generations", "an integer >= 0"),
            (_is_int(self.pairs) and self.pairs >= 1, "pairs", "an integer >= 1"),
            (_is_int(self.elitism) and 0 <= self.elitism < self.population, "elitism", "an integer in [0, population)"),
            (_is_number(self.pressure) and 1 <= self.pressure <= 2, "pressure", "a number in [1, 2]"),
            (_is_number(self.swap) and 0 <= self.swap <= 1, "swap", "a number in [0, 1]"),
            (
                self.mutation_rate is None or (_is_number(self.mutation_rate) and 0 <= self.mutation_rate <= 1),
                "mutation_rate",
                "a number in [0, 1] or null",
            ),
            (_is_int(self.seed) and self.seed >= 0, "seed", "an integer >= 0"),
            (_is_int(self.seeds_per_eval) and self.seeds_per_eval >= 1, "seeds_per_eval", "an integer >= 1"),
            (isinstance(self.reevaluate, bool), "reevaluate", "true or false"),
            (self.executor in EXECUTORS, "executor", f"one of {', '.join(EXECUTORS)}"),
            (self.workers is None or (_is_int(self.workers) and self.workers >= 1), "workers", "an integer >= 1 or null"),
            (self.dask_address is None or isinstance(self.dask_address, str), "dask_address", "an address or 'local'"),
            (self.timeout is None or (_is_number(self.timeout) and self.timeout > 0), "timeout", "seconds > 0 or null"),
        ]
        for ok, name, expected in checks:
            if not ok:
                raise ConfigError(f"{name}={getattr(self, name)!r} must be {expected}")
        if self.dask_address is not None and self.executor != "dask":
            raise ConfigError(f"dask_address={self.dask_address!r} needs executor='dask', got executor={self.executor!r}")

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "the config") -> TuneConfig:
        if not isinstance(data, dict):
            raise ConfigError(f"{source} must be a mapping of settings, got {type(data).__name__}")
        unknown = sorted(set(data) - set(cls.field_names()))
        if unknown:
            raise ConfigError(f"unknown keys {unknown} in {source}; allowed keys: {', '.join(cls.field_names())}")
        if "target" not in data:
            raise ConfigError(f"{source} has no 'target'")
        return cls(**data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> TuneConfig:
        return cls.from_dict(read_yaml(path), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
