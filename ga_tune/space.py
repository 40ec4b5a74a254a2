"""The search space: genes on a grid, and the binary chromosome that concatenates them.

Each gene is a grid of ``n_levels`` values (numbers, or any YAML scalars for a categorical gene). Its code is
``n_bits`` bits, most significant first, and two decodings map a code to a level:

* ``uniform`` (the default): code ``c`` of ``b`` bits is level ``floor(c * n_levels / 2**b)``. Every level then
  gets ``floor`` or ``ceil`` of ``2**b / n_levels`` codes, and ``b`` is the fewest bits that keep every level's share
  of the codes within 1.25x of ``1 / n_levels`` (:func:`uniform_bits`; a power of two of levels needs no spare bit).
  A uniformly random chromosome is then a nearly uniform draw over the grid, and a level's codes are contiguous, so
  flipping a low bit moves to a neighbouring level or stays.
* ``clip`` (the dissertation's): code ``c`` is level ``min(c, n_levels - 1)``, so every code past the last level
  decodes to the top of the range. With 11 bits for three decimals in [0, 1] (``--preset paper``, or ``encoding:
  clip`` and ``bits: 11``) it is exactly the dissertation's ``value = int(bits) / 1000`` clipped (section 3.5); 1047
  of the 2048 codes then decode to 1.0, so about half of a random population has e.g. ``polyak = 1.0``.

Encoding writes a level as its first code: ``decode(encode(p)) == p`` for every grid point ``p``.

A space is declared in Python (``SearchSpace([FloatGene("gamma", 0.0, 1.0, 0.001), IntGene("n_actors", 1, 20)])``)
or in YAML, one mapping per gene, in chromosome order::

    gamma: {type: float, low: 0.0, high: 1.0, step: 0.001}
    n_actors: {type: int, low: 1, high: 20}
    learning_rate: {type: log, low: 1.0e-5, high: 1.0e-2, levels: 64}
    activation: {type: categorical, choices: [relu, tanh, elu]}
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from decimal import Decimal
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ga_tune.errors import ConfigError, read_yaml

Genome = np.ndarray  # 1-d uint8 array of 0/1


def _number(gene: str, key: str, value: Any) -> float:
    # YAML 1.1 reads "1e-5" (no dot) as a string: accept it.
    try:
        if isinstance(value, bool):
            raise TypeError
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"gene {gene!r}: {key}={value!r} must be a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"gene {gene!r}: {key}={value!r} must be finite")
    return number


def _decimals(*numbers: float) -> int:
    """Digits after the point needed to write all of ``numbers`` exactly as typed (0.001 -> 3)."""
    return max(max(0, -int(Decimal(repr(float(x))).normalize().as_tuple().exponent)) for x in numbers)


ENCODINGS = ("uniform", "clip")
#: the most a level's share of the codes may differ from ``1 / n_levels`` under the default (uniform) decoding
UNIFORM_TOLERANCE = 1.25
#: bits per gene of the dissertation's encoding
PAPER_BITS = 11


def code_counts(n_levels: int, bits: int) -> tuple[int, int]:
    """The fewest and the most codes of ``bits`` bits that the uniform decoding maps to one of ``n_levels`` levels."""
    fewest, extra = divmod(1 << bits, n_levels)
    return fewest, fewest + (extra > 0)


def uniform_bits(n_levels: int, tolerance: float = UNIFORM_TOLERANCE) -> int:
    """The fewest bits whose uniform decoding gives every one of ``n_levels`` levels a share of the codes within
    ``tolerance`` times ``1 / n_levels`` (1001 levels: 12 bits, 20 levels: 6, 64 levels: 6)."""
    bits = max(1, math.ceil(math.log2(n_levels)))
    while True:
        fewest, most = code_counts(n_levels, bits)
        if most * n_levels <= tolerance * (1 << bits) and fewest * n_levels * tolerance >= 1 << bits:
            return bits
        bits += 1


@dataclass(frozen=True)
class Gene:
    """A named grid of values. Subclasses define the grid through ``n_levels``, ``value`` and ``index``.

    :param name: the hyperparameter's name (a Python identifier)
    :param bits: bits of the gene's code; ``None``: the fewest that its ``encoding`` allows
    :param encoding: ``uniform`` (every level an even share of the codes) or ``clip`` (the dissertation's: codes
        past the last level decode to the top)
    """

    kind: ClassVar[str]
    name: str
    bits: int | None = field(default=None, kw_only=True)
    encoding: str = field(default="uniform", kw_only=True)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"gene name={self.name!r} must be a Python identifier")
        if self.encoding not in ENCODINGS:
            raise ConfigError(f"gene {self.name!r}: encoding={self.encoding!r} must be one of {', '.join(ENCODINGS)}")
        if self.n_levels < 2:
            raise ConfigError(f"gene {self.name!r} has {self.n_levels} level; a gene needs at least 2")
        if self.bits is None:
            if self.n_bits > 62:
                raise ConfigError(f"gene {self.name!r} has {self.n_levels} levels, too many for 62 bits; use a coarser step")
            return
        least = max(1, math.ceil(math.log2(self.n_levels)))
        if isinstance(self.bits, bool) or not isinstance(self.bits, int) or not least <= self.bits <= 62:
            raise ConfigError(
                f"gene {self.name!r}: bits={self.bits!r} cannot hold its {self.n_levels} levels; use bits in [{least}, 62]"
            )
        if self.encoding == "uniform" and self.bits < uniform_bits(self.n_levels):
            fewest, most = code_counts(self.n_levels, self.bits)
            raise ConfigError(
                f"gene {self.name!r}: bits={self.bits} would give some of its {self.n_levels} levels {most} codes and "
                f"others {fewest}; use bits >= {uniform_bits(self.n_levels)} (or encoding: clip, the dissertation's)"
            )

    @property
    def n_levels(self) -> int:
        raise NotImplementedError

    def value(self, index: int) -> Any:
        """The grid value at ``index`` (0 <= index < n_levels)."""
        raise NotImplementedError

    def index(self, value: Any) -> int:
        """The grid index nearest to ``value``, clipped into the range."""
        raise NotImplementedError

    @property
    def min_bits(self) -> int:
        """The fewest bits its encoding allows (``clip``: enough codes for the levels; ``uniform``: see
        :func:`uniform_bits`)."""
        if self.encoding == "uniform":
            return uniform_bits(self.n_levels)
        return max(1, math.ceil(math.log2(self.n_levels)))

    @property
    def n_bits(self) -> int:
        return self.min_bits if self.bits is None else self.bits

    def level(self, code: int) -> int:
        """The grid index that ``code`` (an ``n_bits``-bit integer) decodes to."""
        if self.encoding == "uniform":
            return (code * self.n_levels) >> self.n_bits
        return min(code, self.n_levels - 1)

    def code(self, level: int) -> int:
        """The first code that decodes to grid index ``level``."""
        if self.encoding == "uniform":
            return -((-level << self.n_bits) // self.n_levels)  # ceil(level * 2**bits / n_levels)
        return level

    def decode_code(self, code: int) -> Any:
        return self.value(self.level(code))

    def to_dict(self, *, resolved: bool = False) -> dict[str, Any]:
        """The YAML mapping of the gene; ``resolved`` also writes its bits and encoding when they are the defaults,
        so that a run's ``config.yaml`` does not depend on how a later version picks them."""
        spec: dict[str, Any] = {"type": self.kind}
        for key, value in asdict(self).items():
            if key not in ("name", "bits", "encoding"):
                spec[key] = list(value) if isinstance(value, tuple) else value
        if resolved or self.bits is not None:
            spec["bits"] = self.n_bits
        if resolved or self.encoding != "uniform":
            spec["encoding"] = self.encoding
        return spec


@dataclass(frozen=True)
class FloatGene(Gene):
    """Floats ``low, low + step, ..., high``; ``high - low`` must be a whole number of steps."""

    kind: ClassVar[str] = "float"
    low: float = 0.0
    high: float = 1.0
    step: float = 0.001

    def __post_init__(self) -> None:
        low, high, step = (_number(self.name, k, getattr(self, k)) for k in ("low", "high", "step"))
        if not (step > 0 and high > low):
            raise ConfigError(f"gene {self.name!r}: needs low < high and step > 0, got {low=}, {high=}, {step=}")
        steps = (high - low) / step
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError(f"gene {self.name!r}: high - low = {high - low} is not a whole number of steps of {step}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "step", step)
        super().__post_init__()

    @property
    def n_levels(self) -> int:
        return round((self.high - self.low) / self.step) + 1

    def value(self, index: int) -> float:
        return round(self.low + index * self.step, _decimals(self.low, self.step))

    def index(self, value: float) -> int:
        return min(max(round((value - self.low) / self.step), 0), self.n_levels - 1)


@dataclass(frozen=True)
class IntGene(Gene):
    """Integers ``low, low + step, ..., high``."""

    kind: ClassVar[str] = "int"
    low: int = 0
    high: int = 1
    step: int = 1

    def __post_init__(self) -> None:
        for key in ("low", "high", "step"):
            value = getattr(self, key)
            if isinstance(value, bool) or _number(self.name, key, value) != int(_number(self.name, key, value)):
                raise ConfigError(f"gene {self.name!r}: {key}={value!r} must be an integer")
            object.__setattr__(self, key, int(_number(self.name, key, value)))
        if not (self.step > 0 and self.high > self.low and (self.high - self.low) % self.step == 0):
            raise ConfigError(
                f"gene {self.name!r}: needs low < high, step > 0 and high - low a multiple of step, "
                f"got low={self.low}, high={self.high}, step={self.step}"
            )
        super().__post_init__()

    @property
    def n_levels(self) -> int:
        return (self.high - self.low) // self.step + 1

    def value(self, index: int) -> int:
        return self.low + index * self.step

    def index(self, value: float) -> int:
        return min(max(round((value - self.low) / self.step), 0), self.n_levels - 1)


@dataclass(frozen=True)
class LogFloatGene(Gene):
    """``levels`` floats spaced evenly in log scale from ``low`` to ``high`` (both > 0), kept to 6 significant digits."""

    kind: ClassVar[str] = "log"
    low: float = 1e-5
    high: float = 1e-2
    levels: int = 64

    def __post_init__(self) -> None:
        low, high = _number(self.name, "low", self.low), _number(self.name, "high", self.high)
        if not (0 < low < high):
            raise ConfigError(f"gene {self.name!r}: a log gene needs 0 < low < high, got {low=}, {high=}")
        if isinstance(self.levels, bool) or not isinstance(self.levels, int) or self.levels < 2:
            raise ConfigError(f"gene {self.name!r}: levels={self.levels!r} must be an integer >= 2")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        super().__post_init__()

    @property
    def n_levels(self) -> int:
        return self.levels

    def value(self, index: int) -> float:
        exponent = math.log(self.low) + index * (math.log(self.high) - math.log(self.low)) / (self.levels - 1)
        return float(f"{math.exp(exponent):.6g}")

    def index(self, value: float) -> int:
        if value <= self.low:
            return 0
        position = (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return min(round(position * (self.levels - 1)), self.levels - 1)


YAML_SCALARS = (str, int, float, bool, type(None))


@dataclass(frozen=True)
class CategoricalGene(Gene):
    """One of ``choices``: any YAML scalars (strings, numbers, booleans, null), in the order given.

    :param choices: at least two distinct values; ``1`` and ``true`` are distinct choices
    """

    kind: ClassVar[str] = "categorical"
    choices: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        choices = self.choices
        if isinstance(choices, str | bytes) or not isinstance(choices, Sequence):
            raise ConfigError(f"gene {self.name!r}: choices={choices!r} must be a list of values")
        for choice in choices:
            if not isinstance(choice, YAML_SCALARS) or (isinstance(choice, float) and not math.isfinite(choice)):
                raise ConfigError(
                    f"gene {self.name!r}: choice {choice!r} must be a string, a finite number, true, false or null"
                )
        if len(choices) < 2:
            raise ConfigError(f"gene {self.name!r}: choices={list(choices)!r} must hold at least 2 values")
        keys = [_choice_key(c) for c in choices]
        repeated = sorted({repr(c) for c, k in zip(choices, keys) if keys.count(k) > 1})
        if repeated:
            raise ConfigError(f"gene {self.name!r}: choices must be distinct, repeated: {', '.join(repeated)}")
        object.__setattr__(self, "choices", tuple(choices))
        super().__post_init__()

    @property
    def n_levels(self) -> int:
        return len(self.choices)

    def value(self, index: int) -> Any:
        return self.choices[index]

    def index(self, value: Any) -> int:
        key = _choice_key(value)
        for i, choice in enumerate(self.choices):
            if _choice_key(choice) == key:
                return i
        raise ConfigError(f"gene {self.name!r}: {value!r} is not one of its choices {list(self.choices)}")


def _choice_key(value: Any) -> tuple[str, Any]:
    # True == 1 == 1.0 in Python; as choices they are different values.
    return (type(value).__name__, value)


GENE_TYPES: dict[str, type[Gene]] = {"float": FloatGene, "int": IntGene, "log": LogFloatGene, "categorical": CategoricalGene}


def gene_from_dict(name: str, spec: Mapping[str, Any]) -> Gene:
    """Build a gene from its YAML mapping (``{type: float, low: 0, high: 1, step: 0.001}``)."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise ConfigError(f"gene {name!r}: {spec!r} must be a mapping with a 'type' ({', '.join(GENE_TYPES)})")
    kind = spec["type"]
    if kind not in GENE_TYPES:
        raise ConfigError(f"gene {name!r}: unknown type={kind!r}; use one of {', '.join(GENE_TYPES)}")
    cls = GENE_TYPES[kind]
    allowed = [f.name for f in fields(cls) if f.name != "name"]
    unknown = sorted(set(spec) - {"type", *allowed})
    if unknown:
        raise ConfigError(f"gene {name!r}: unknown keys {unknown} for a {kind} gene; allowed: {', '.join(allowed)}")
    return cls(name, **{k: v for k, v in spec.items() if k != "type"})


def read_space_file(path: str | Path, *, what: str) -> dict[str, Any]:
    """The gene mapping of a search-space YAML file; an empty file or a non-mapping is a one-line ``ConfigError``.

    :param what: how the message names the file (``--space``)
    """
    spec = read_yaml(path, what=what)
    if not isinstance(spec, dict) or not spec:
        raise ConfigError(
            f"{what} {str(path)!r} holds no genes: write one mapping per gene, e.g. `x: {{type: int, low: 0, high: 9}}`"
        )
    return spec


class SearchSpace:
    """An ordered list of genes and the binary chromosome that concatenates their codes.

    :param genes: the genes, in chromosome order; names must be unique
    """

    def __init__(self, genes: Iterable[Gene]) -> None:
        self.genes: tuple[Gene, ...] = tuple(genes)
        if not self.genes:
            raise ConfigError("a search space needs at least one gene")
        names = [gene.name for gene in self.genes]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ConfigError(f"gene names must be unique, repeated: {duplicates}")
        self.names: tuple[str, ...] = tuple(names)
        self._weights = [1 << np.arange(g.n_bits - 1, -1, -1, dtype=np.int64) for g in self.genes]
        self._offsets = np.cumsum([0] + [g.n_bits for g in self.genes])

    @property
    def n_bits(self) -> int:
        return int(self._offsets[-1])

    @property
    def size(self) -> int:
        """The number of distinct decoded points."""
        return math.prod(g.n_levels for g in self.genes)

    def decode(self, genome: Genome) -> dict[str, Any]:
        """``{name: value}`` of a chromosome."""
        genome = np.asarray(genome)
        if genome.shape != (self.n_bits,):
            raise ValueError(f"genome has shape {genome.shape}, the space needs ({self.n_bits},)")
        params = {}
        for gene, weights, start in zip(self.genes, self._weights, self._offsets):
            code = int(genome[start : start + gene.n_bits].astype(np.int64) @ weights)
            params[gene.name] = gene.decode_code(code)
        return params

    def encode(self, params: Mapping[str, Any]) -> Genome:
        """The chromosome of the grid point nearest to ``params`` (one value per gene), each level as its first code."""
        missing = [n for n in self.names if n not in params]
        if missing:
            raise ConfigError(f"cannot encode: values missing for genes {missing}")
        bits = []
        for gene, weights in zip(self.genes, self._weights):
            value = params[gene.name]
            level = gene.index(value if isinstance(gene, CategoricalGene) else float(value))
            bits.append((gene.code(level) & weights) > 0)
        return np.concatenate(bits).astype(np.uint8)

    def random_genome(self, rng: np.random.Generator) -> Genome:
        """Uniformly random bits."""
        return rng.integers(0, 2, size=self.n_bits, dtype=np.uint8)

    def with_encoding(self, encoding: str | None = None, bits: int | None = None) -> SearchSpace:
        """The same genes, each with ``encoding`` and written in ``bits`` bits where given (``"clip"`` and ``11``:
        the dissertation's encoding)."""
        changes = {k: v for k, v in (("encoding", encoding), ("bits", bits)) if v is not None}
        return SearchSpace(type(g)(**{**asdict(g), **changes}) for g in self.genes)

    def with_bits(self, bits: int) -> SearchSpace:
        """The same genes, each clipped into ``bits`` bits, as before ``encoding`` existed (11: the dissertation's).
        Kept for old callers: it is ``with_encoding("clip", bits)``."""
        return self.with_encoding("clip", bits)

    def setting_key(self, params: Mapping[str, Any]) -> str:
        """The decoded values as a string: equal for two chromosomes that decode to the same setting."""
        return json.dumps([params[name] for name in self.names])

    def to_dict(self, *, resolved: bool = False) -> dict[str, dict[str, Any]]:
        """``{name: gene mapping}``; ``resolved`` writes every gene's bits and encoding (see :meth:`Gene.to_dict`)."""
        return {gene.name: gene.to_dict(resolved=resolved) for gene in self.genes}

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any]) -> SearchSpace:
        if not isinstance(spec, Mapping) or not spec:
            raise ConfigError(f"a search space must be a non-empty mapping of gene name -> gene spec, got {spec!r}")
        return cls(gene_from_dict(str(name), gene) for name, gene in spec.items())

    @classmethod
    def from_yaml(cls, path: str | Path) -> SearchSpace:
        return cls.from_dict(read_space_file(path, what="the search space"))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SearchSpace) and self.genes == other.genes

    def __hash__(self) -> int:
        return hash(self.genes)

    def __repr__(self) -> str:
        return f"SearchSpace({list(self.genes)!r})"


def genome_key(genome: Genome) -> str:
    """The chromosome as a '0'/'1' string (journal and cache key)."""
    return "".join("1" if bit else "0" for bit in np.asarray(genome).tolist())


def genome_from_key(key: str) -> Genome:
    if set(key) - {"0", "1"}:
        raise ValueError(f"{key=} is not a string of 0 and 1")
    return (np.frombuffer(key.encode(), dtype=np.uint8) - ord("0")).astype(np.uint8)


def as_genomes(genomes: Sequence[Genome]) -> np.ndarray:
    return np.stack([np.asarray(g, dtype=np.uint8) for g in genomes])
