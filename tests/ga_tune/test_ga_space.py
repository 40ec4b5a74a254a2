"""Genes and the binary chromosome: bit counts, exact round trips on the grid, clipping, YAML specs."""

import numpy as np
import pytest
import yaml

from ga_tune.errors import ConfigError
from ga_tune.space import FloatGene, IntGene, LogFloatGene, SearchSpace, genome_from_key, genome_key
from ga_tune.targets.ddpg_her import paper_space


def codes(gene):
    """Every in-range code of a single-gene space, as chromosomes."""
    space = SearchSpace([gene])
    weights = 1 << np.arange(gene.n_bits - 1, -1, -1)
    return space, [((code & weights) > 0).astype(np.uint8) for code in range(gene.n_levels)]


def test_bit_counts_follow_range_and_step():
    assert FloatGene("a", 0.0, 1.0, 0.001).n_levels == 1001
    assert FloatGene("a", 0.0, 1.0, 0.001).n_bits == 10  # 1024 >= 1001 codes
    assert FloatGene("a", 0.0, 1.0, 0.001, bits=11).n_bits == 11  # the dissertation's encoding
    assert IntGene("n", 0, 999).n_bits == 10
    assert IntGene("n", 1, 2).n_bits == 1
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=64).n_bits == 6
    assert paper_space().n_bits == 60
    assert paper_space().with_bits(11).n_bits == 66  # SPEC: 66 bits for the six RL hyperparameters


@pytest.mark.parametrize(
    "gene",
    [
        FloatGene("x", 0.0, 1.0, 0.001),
        FloatGene("x", -5.0, 5.0, 0.01),
        IntGene("n", 0, 999),
        IntGene("n", 2, 40, step=2),
        LogFloatGene("lr", 1e-5, 1e-2, levels=100),
    ],
)
def test_encode_decode_are_exact_inverses_on_the_grid(gene):
    space, genomes = codes(gene)
    values = [space.decode(g)[gene.name] for g in genomes]
    assert len(set(values)) == gene.n_levels  # every code a distinct grid value
    assert values[0] == gene.value(0) and values[-1] == gene.value(gene.n_levels - 1)
    for genome, value in zip(genomes, values):
        assert np.array_equal(space.encode({gene.name: value}), genome)
        assert space.decode(space.encode({gene.name: value}))[gene.name] == value


def test_float_values_are_written_with_the_steps_decimals():
    gene = FloatGene("x", 0.0, 1.0, 0.001)
    assert [gene.value(i) for i in (0, 1, 597, 1000)] == [0.0, 0.001, 0.597, 1.0]
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=4).value(3) == 0.01
    assert LogFloatGene("lr", 1e-5, 1e-2, levels=4).value(1) == 0.0001


def test_codes_past_the_range_clip_to_the_top():
    space = SearchSpace([FloatGene("x", 0.0, 1.0, 0.001, bits=11)])
    assert space.decode(np.ones(11, dtype=np.uint8)) == {"x": 1.0}  # code 2047
    assert space.decode(genome_from_key("01111101000")) == {"x": 1.0}  # code 1000
    assert space.decode(genome_from_key("01111100111")) == {"x": 0.999}
    assert np.array_equal(space.encode({"x": 7.5}), genome_from_key("01111101000"))  # encoding clips too


def test_multi_gene_round_trip_and_key():
    space = SearchSpace([FloatGene("g", 0.0, 1.0, 0.001), IntGene("n", 1, 20), LogFloatGene("lr", 1e-4, 1e-1, levels=32)])
    rng = np.random.default_rng(0)
    for _ in range(200):
        params = {
            "g": space.genes[0].value(int(rng.integers(1001))),
            "n": int(rng.integers(1, 21)),
            "lr": space.genes[2].value(int(rng.integers(32))),
        }
        genome = space.encode(params)
        assert genome.shape == (space.n_bits,) and space.decode(genome) == params
        assert np.array_equal(genome_from_key(genome_key(genome)), genome)


def test_yaml_spec_round_trip(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text(
        "gamma: {type: float, low: 0.9, high: 1.0, step: 0.001}\nn: {type: int, low: 1, high: 20}\n"
        "lr: {type: log, low: 1e-5, high: 1e-2, levels: 64, bits: 8}\n"
    )
    space = SearchSpace.from_yaml(path)
    assert space.names == ("gamma", "n", "lr") and space.genes[2].low == 1e-5 and space.genes[2].n_bits == 8
    assert SearchSpace.from_dict(yaml.safe_load(yaml.safe_dump(space.to_dict(), sort_keys=False))) == space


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
        ({"1x": {"type": "int", "low": 0, "high": 1}}, "must be a Python identifier"),
        ({}, "non-empty mapping"),
    ],
)
def test_bad_gene_specs_name_the_problem(spec, message):
    with pytest.raises(ConfigError, match=message):
        SearchSpace.from_dict(spec)
