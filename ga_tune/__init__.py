"""ga_tune: a genetic-algorithm hyperparameter tuner (GA+DDPG+HER, GA-LIMO) with isolated, resumable evaluations.

The pieces, one module each: :mod:`~ga_tune.space` (genes and chromosomes), :mod:`~ga_tune.operators` (rank
selection, uniform crossover, flip mutation), :mod:`~ga_tune.engine` (the ask/tell GA), :mod:`~ga_tune.targets`
(the black boxes and their registry), :mod:`~ga_tune.executors` (serial, process, Dask), :mod:`~ga_tune.journal`
(the run directory's files), :mod:`~ga_tune.tuner` (the loop, resume), :mod:`~ga_tune.report` and
:mod:`~ga_tune.cli` (``ga-tune``). Nothing here imports torch, SB3 or a plug-in package until a target runs.
"""

from ga_tune.config import TuneConfig
from ga_tune.engine import Candidate, GeneticAlgorithm
from ga_tune.errors import ConfigError
from ga_tune.space import CategoricalGene, FloatGene, IntGene, LogFloatGene, SearchSpace
from ga_tune.targets import Target, TargetSpec, available_targets, get_target
from ga_tune.tuner import resume, start

__all__ = [
    "Candidate",
    "CategoricalGene",
    "ConfigError",
    "FloatGene",
    "GeneticAlgorithm",
    "IntGene",
    "LogFloatGene",
    "SearchSpace",
    "Target",
    "TargetSpec",
    "TuneConfig",
    "available_targets",
    "get_target",
    "resume",
    "start",
]
