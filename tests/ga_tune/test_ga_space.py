"""Genes and the binary chromosome: even shares of the codes, round trips on the grid, clipping, categorical genes,
YAML specs."""

import math
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
import yaml

from ga_tune.errors import ConfigError
from ga_tune.space import (
    PAPER_BITS,
    CategoricalGene,
    FloatGene,
    IntGene,
    LogFloatGene,
    SearchSpace,
    genome_from_key,
    genome_key,
    uniform_bits,
)
from sb3_aacher.ga_targets.ddpg_her import paper_space


def all_codes(gene):
    """Every code of a single-gene space, as chromosomes."""
    weights = 1 << np.arange(gene.n_bits - 1, -1, -1)
    return [((code & weights) > 0).astype(np.uint8) for code in range(2**gene.n_bits)]


#: the genes of the issue that the old decoding biased towards their top value, and more of every type
SHARE_GENES = [
    IntGene("n_actors", 1, 20),
    IntGene("five", 1, 5),
    IntGene("n_batches", 10, 100, step=10),
    IntGene("switch", 0, 1),
    IntGene("n", 0, 999),
    LogFloatGene("lr", 1e-5, 1e-2, levels=10),
    LogFloatGene("lr", 1e-5, 1e-2, levels=64),
    FloatGene("gamma", 0.9, 1.0, 0.001),
    FloatGene("x", 0.0, 1.0, 0.001),
    FloatGene("x", -5.0, 5.0, 0.01),
    CategoricalGene("act", choices=["relu", "tanh", "elu"]),
    CategoricalGene("mixed", choices=[1, True, "1", None, 0.5, "x", False]),
]


def test_bit_counts_follow_range_and_step():
    assert FloatGene("a", 0.0, 1.0, 0.001).n_levels == 1001
    assert FloatGene("a", 0.0, 1.0, 0.001).n_bits == 12  # 4096 codes: 4 or 5 per level, within 1.25x of even
    assert FloatGene("a", 0.0, 1.0, 0.001, encoding="clip").n_bits == 10  # clipping needs only 1024 >= 1001 codes
    assert IntGene("n", 1, 2).n_bits == 1 and IntGene("n", 1, 4).n_bits == 2  # powers of two need no spare bit
    assert IntGene("n", 1, 20).n_bits == 6 and IntGene("n", 1, 3).n_bits == 4
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=64).n_bits == 6
    assert [uniform_bits(n) for n in (2, 3, 5, 10, 64, 100, 1001)] == [1, 4, 4, 5, 6, 9, 12]
    assert paper_space().n_bits == 72
    assert paper_space().with_encoding("clip", PAPER_BITS).n_bits == 66  # section 3.5: 66 bits for the six RL hyperparameters


@pytest.mark.parametrize("gene", SHARE_GENES, ids=lambda g: f"{g.kind}-{g.n_levels}")
def test_every_level_gets_an_even_share_of_the_codes(gene):
    """Uniform decoding: over all 2**bits codes (a uniformly random genome), each level within 1.25x of 1/L."""
    space = SearchSpace([gene])
    counts = Counter(space.setting_key(space.decode(g)) for g in all_codes(gene))
    assert len(counts) == gene.n_levels  # every level reachable
    shares = np.array(list(counts.values())) / 2**gene.n_bits
    assert shares.max() <= 1.25 / gene.n_levels and shares.min() >= 1 / (1.25 * gene.n_levels)


def test_random_genomes_draw_levels_evenly_in_a_mixed_space():
    space = SearchSpace(
        [IntGene("n", 1, 20), CategoricalGene("c", choices=["a", "b", "c"]), LogFloatGene("lr", 1e-4, 1e-1, levels=10)]
    )
    rng = np.random.default_rng(0)
    draws = [space.decode(space.random_genome(rng)) for _ in range(30_000)]
    for gene in space.genes:
        levels, codes = gene.n_levels, 2**gene.n_bits
        # independently of the gene's own decoding: level i has the codes c with floor(c * L / 2**bits) == i
        expected = [
            math.ceil(Fraction((i + 1) * codes, levels)) - math.ceil(Fraction(i * codes, levels)) for i in range(levels)
        ]
        assert max(expected) / codes <= 1.25 / levels and min(expected) / codes >= 1 / (1.25 * levels)
        decoded = Counter(SearchSpace([gene]).decode(genome)[gene.name] for genome in all_codes(gene))
        assert [decoded[gene.value(i)] for i in range(levels)] == expected
        counts = Counter(d[gene.name] for d in draws)
        assert len(counts) == levels
        for index in range(levels):
            share = expected[index] / codes
            observed = counts[gene.value(index)] / len(draws)
            assert abs(observed - share) < 5 * np.sqrt(share * (1 - share) / len(draws))


def test_the_old_clipped_decoding_is_what_the_issue_measured():
    """The dissertation's encoding, kept as an option: 11 bits, codes past the last level decode to the top."""
    gene = IntGene("n_actors", 1, 20, encoding="clip")
    values = [SearchSpace([gene]).decode(g)["n_actors"] for g in all_codes(gene)]
    assert values.count(20) / len(values) == pytest.approx(0.406, abs=0.001)  # 13 of 32 codes: 41 %, not 5 %


@pytest.mark.parametrize("gene", SHARE_GENES + [FloatGene("x", 0.0, 1.0, 0.001, encoding="clip", bits=11)], ids=str)
def test_encode_then_decode_is_the_identity_on_the_grid(gene):
    space = SearchSpace([gene])
    for index in range(gene.n_levels):
        value = gene.value(index)
        genome = space.encode({gene.name: value})
        assert space.decode(genome)[gene.name] == value and type(space.decode(genome)[gene.name]) is type(value)
        assert gene.level(int("".join(map(str, genome)), 2)) == index


def test_float_values_are_written_with_the_steps_decimals():
    gene = FloatGene("x", 0.0, 1.0, 0.001)
    assert [gene.value(i) for i in (0, 1, 597, 1000)] == [0.0, 0.001, 0.597, 1.0]
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=4).value(3) == 0.01
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=4).value(1) == 0.0001


def test_clip_encoding_is_the_papers_int_over_1000():
    space = SearchSpace([FloatGene("x", 0.0, 1.0, 0.001, bits=PAPER_BITS, encoding="clip")])
    assert space.decode(np.ones(11, dtype=np.uint8)) == {"x": 1.0}  # code 2047
    assert space.decode(genome_from_key("01111101000")) == {"x": 1.0}  # code 1000
    assert space.decode(genome_from_key("01111100111")) == {"x": 0.999}
    assert space.decode(genome_from_key("00000000101")) == {"x": 0.005}
    assert np.array_equal(space.encode({"x": 7.5}), genome_from_key("01111101000"))  # encoding clips too


def test_uniform_decoding_is_floor_of_code_times_levels_over_codes():
    gene = IntGene("n", 0, 2)  # 3 levels, 4 bits
    assert [gene.level(c) for c in range(16)] == [0] * 6 + [1] * 5 + [2] * 5


def test_multi_gene_round_trip_and_key():
    space = SearchSpace(
        [
            FloatGene("g", 0.0, 1.0, 0.001),
            IntGene("n", 1, 20),
            LogFloatGene("lr", 1e-4, 1e-1, levels=32),
            CategoricalGene("c", choices=["a", 2, None]),
        ]
    )
    rng = np.random.default_rng(0)
    for _ in range(200):
        params = {
            "g": space.genes[0].value(int(rng.integers(1001))),
            "n": int(rng.integers(1, 21)),
            "lr": space.genes[2].value(int(rng.integers(32))),
            "c": ["a", 2, None][int(rng.integers(3))],
        }
        genome = space.encode(params)
        assert genome.shape == (space.n_bits,) and space.decode(genome) == params
        assert np.array_equal(genome_from_key(genome_key(genome)), genome)


def test_yaml_spec_round_trip(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text(
        "gamma: {type: float, low: 0.9, high: 1.0, step: 0.001}\nn: {type: int, low: 1, high: 20}\n"
        "lr: {type: log, low: 1e-5, high: 1e-2, levels: 64, bits: 8}\n"
        "act: {type: categorical, choices: [relu, 3, 0.5, true, null, '1']}\n"
    )
    space = SearchSpace.from_yaml(path)
    assert space.names == ("gamma", "n", "lr", "act") and space.genes[2].low == 1e-5 and space.genes[2].n_bits == 8
    assert space.genes[3].choices == ("relu", 3, 0.5, True, None, "1")
    for resolved in (False, True):
        text = yaml.safe_dump(space.to_dict(resolved=resolved), sort_keys=False)
        assert SearchSpace.from_dict(yaml.safe_load(text)).to_dict(resolved=True) == space.to_dict(resolved=True)
    assert SearchSpace.from_dict(space.to_dict()) == space


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"x": {"type": "float", "low": 0, "high": 1, "stp": 0.1}}, "unknown keys \\['stp'\\]"),
        ({"x": {"type": "quantum"}}, "unknown type='quantum'"),
        ({"x": {"low": 0}}, "must be a mapping with a 'type'"),
        ({"x": {"type": "float", "low": 0, "high": 1, "step": 0.3}}, "not a whole number of steps"),
        ({"x": {"type": "float", "low": 1, "high": 0, "step": 0.1}}, "needs low < high"),
        ({"x": {"type": "int", "low": 0, "high": 9.5}}, "must be an integer"),
        ({"x": {"type": "log", "low": 0, "high": 1}}, "needs 0 < low < high"),
        ({"x": {"type": "float", "low": "a", "high": 1, "step": 0.1}}, "low='a' must be a number"),
        ({"x": {"type": "int", "low": 0, "high": 999, "bits": 9}}, "bits=9 cannot hold its 1000 levels"),
        ({"x": {"type": "int", "low": 0, "high": 999, "bits": 10}}, "bits=10 would give some of its 1000 levels 2 codes"),
        ({"x": {"type": "int", "low": 0, "high": 1, "encoding": "gray"}}, "encoding='gray' must be one of uniform, clip"),
        ({"x": {"type": "categorical", "choices": "abc"}}, "must be a list of values"),
        ({"x": {"type": "categorical", "choices": ["a"]}}, "must hold at least 2 values"),
        ({"x": {"type": "categorical", "choices": ["a", "b", "a"]}}, "choices must be distinct, repeated: 'a'"),
        ({"x": {"type": "categorical", "choices": ["a", [1, 2]]}}, "choice \\[1, 2\\] must be a string, a finite number"),
        ({"x": {"type": "categorical", "choices": ["a", "b"], "low": 0}}, "unknown keys \\['low'\\] for a categorical gene"),
        ({"1x": {"type": "int", "low": 0, "high": 1}}, "must be a Python identifier"),
        ({}, "non-empty mapping"),
    ],
)
def test_bad_gene_specs_name_the_problem(spec, message):
    with pytest.raises(ConfigError, match=message):
        SearchSpace.from_dict(spec)


def test_the_old_names_keep_their_old_meaning():
    space = SearchSpace([IntGene("n", 1, 20), FloatGene("x", 0.0, 1.0, 0.001)])
    assert space.with_bits(11) == space.with_encoding("clip", 11)  # with_bits clipped, as before encodings existed
    assert space.with_bits(11).n_bits == 22 and space.with_bits(11).genes[0].encoding == "clip"
    assert (IntGene("n", 1, 20).min_bits, IntGene("n", 1, 20, encoding="clip").min_bits) == (6, 5)
