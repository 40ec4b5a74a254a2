"""The search space: genes on a grid, and the binary chromosome that concatenates them.

Each gene is a grid of ``n_levels`` values; its binary code is the grid index written in ``n_bits`` bits (most
significant first). ``n_bits`` defaults to the fewest bits that hold every level, ``ceil(log2(n_levels))``; codes past
the last level decode to the top of the range ("decoding clips into the range"). The dissertation's encoding used 11
bits for three decimals in [0, 1] (1001 levels, which 10 bits already hold); ``bits=11`` (or ``ga-tune --bits 11``)
reproduces it, at the price of mapping 1047 of its 2048 codes onto the top value. On the grid, encoding and decoding
are exact inverses: ``decode(encode(p)) == p`` and ``encode(decode(g)) == g`` for every code inside the range.

A space is declared in Python (``SearchSpace([FloatGene("gamma", 0.0, 1.0, 0.001), IntGene("n_actors", 1, 20)])``)
or in YAML, one mapping per gene, in chromosome order::

    gamma: {type: float, low: 0.0, high: 1.0, step: 0.001}
    n_actors: {type: int, low: 1, high: 20}
    learning_rate: {type: log, low: 1.0e-5, high: 1.0e-2, levels: 64}
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml

from ga_tune.errors import ConfigError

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


@dataclass(frozen=True)
class Gene:
    """A named grid of values. Subclasses define the grid through ``n_levels``, ``value`` and ``index``."""

    kind: ClassVar[str]
    name: str
    bits: int | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"gene name={self.name!r} must be a Python identifier")
        if self.bits is not None and (not isinstance(self.bits, int) or self.bits < self.min_bits):
            raise ConfigError(
                f"gene {self.name!r}: bits={self.bits!r} cannot hold its {self.n_levels} levels; use bits >= {self.min_bits}"
            )

    @property
    def n_levels(self) -> int:
        raise NotImplementedError

    def value(self, index: int) -> float | int:
        """The grid value at ``index`` (0 <= index < n_levels)."""
        raise NotImplementedError

    def index(self, value: float) -> int:
        """The grid index nearest to ``value``, clipped into the range."""
        raise NotImplementedError

    @property
    def min_bits(self) -> int:
        return max(1, math.ceil(math.log2(self.n_levels)))

    @property
    def n_bits(self) -> int:
        return self.min_bits if self.bits is None else self.bits

    def decode_code(self, code: int) -> float | int:
        return self.value(min(code, self.n_levels - 1))

    def to_dict(self) -> dict[str, Any]:
        spec = {"type": self.kind, **{k: v for k, v in asdict(self).items() if k != "name" and v is not None}}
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


GENE_TYPES: dict[str, type[Gene]] = {"float": FloatGene, "int": IntGene, "log": LogFloatGene}


def gene_from_dict(name: str, spec: Mapping[str, Any]) -> Gene:
    """Build a gene from its YAML mapping (``{type: float, low: 0, high: 1, step: 0.001}``)."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise ConfigError(f"gene {name!r}: {spec!r} must be a mapping with a 'type' ({', '.join(GENE_TYPES)})")
    kind = spec["type"]
    if kind not in GENE_TYPES:
        raise ConfigError(f"gene {name!r}: unknown type={kind!r}; use one of {', '.join(GENE_TYPES)}")
    cls = GENE_TYPES[kind]
    allowed = [f for f in cls.__dataclass_fields__ if f != "name"]
    unknown = sorted(set(spec) - {"type", *allowed})
    if unknown:
        raise ConfigError(f"gene {name!r}: unknown keys {unknown} for a {kind} gene; allowed: {', '.join(allowed)}")
    return cls(name, **{k: v for k, v in spec.items() if k != "type"})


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

    def decode(self, genome: Genome) -> dict[str, float | int]:
        """``{name: value}`` of a chromosome."""
        genome = np.asarray(genome)
        if genome.shape != (self.n_bits,):
            raise ValueError(f"genome has shape {genome.shape}, the space needs ({self.n_bits},)")
        params = {}
        for gene, weights, start in zip(self.genes, self._weights, self._offsets):
            code = int(genome[start : start + gene.n_bits].astype(np.int64) @ weights)
            params[gene.name] = gene.decode_code(code)
        return params

    def encode(self, params: Mapping[str, float]) -> Genome:
        """The chromosome of the grid point nearest to ``params`` (one value per gene)."""
        missing = [n for n in self.names if n not in params]
        if missing:
            raise ConfigError(f"cannot encode: values missing for genes {missing}")
        bits = []
        for gene, weights in zip(self.genes, self._weights):
            bits.append((gene.index(float(params[gene.name])) & weights) > 0)
        return np.concatenate(bits).astype(np.uint8)

    def random_genome(self, rng: np.random.Generator) -> Genome:
        """Uniformly random bits."""
        return rng.integers(0, 2, size=self.n_bits, dtype=np.uint8)

    def with_bits(self, bits: int) -> SearchSpace:
        """The same genes, each written in ``bits`` bits (``11`` is the dissertation's encoding)."""
        return SearchSpace(type(g)(**{**asdict(g), "bits": bits}) for g in self.genes)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {gene.name: gene.to_dict() for gene in self.genes}

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any]) -> SearchSpace:
        if not isinstance(spec, Mapping) or not spec:
            raise ConfigError(f"a search space must be a non-empty mapping of gene name -> gene spec, got {spec!r}")
        return cls(gene_from_dict(str(name), gene) for name, gene in spec.items())

    @classmethod
    def from_yaml(cls, path: str | Path) -> SearchSpace:
        try:
            spec = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as error:
            raise ConfigError(f"cannot read the search space {str(path)!r}: {error}") from None
        return cls.from_dict(spec)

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
