"""rl-zoo3 Optuna samplers for ``aacher-zoo train -optimize``: ga-tune's search, so the two tuners can be compared.

rl-zoo3 looks a sampler up in ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER[algo]`` and calls it as
``sampler(trial, n_actions, n_envs, additional_args)`` for the constructor keywords of one trial; to train a stored
trial again (``--storage ... --study-name ... --trial-id N``) it turns the trial's parameters into keywords with
``HYPERPARAMS_CONVERTER[algo]``. :func:`sb3_aacher.zoo.register_algorithms` adds :data:`SAMPLERS` and
:data:`CONVERTERS` there.

``aacher`` and ``ddpg_her`` both search the six genes of GA+DDPG+HER, ``ga-tune --target ddpg_her``'s default space
(:func:`sb3_aacher.ga_targets.ddpg_her.paper_space`): ``polyak``, ``gamma``, ``critic_lr``, ``actor_lr``,
``random_eps`` and ``noise_eps``, each in [0, 1] in steps of 0.001, turned into keywords exactly as the GA target
does (:func:`~sb3_aacher.ga_targets.ddpg_her.sb3_keywords`: SB3's ``tau = 1 - polyak``). Everything else, ``n_actors``
and ``n_critics`` included, is the config's (and ``--variant``'s). rl-zoo3 scores a trial by the mean evaluation
reward, ga-tune by epochs to a target success rate: same space and budget, different fitness.

Only :mod:`sb3_aacher.zoo` imports this module, after rl-zoo3, which imports optuna.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

from ga_tune.space import FloatGene
from sb3_aacher.ga_targets.ddpg_her import paper_space, sb3_keywords


def convert_params(params: dict[str, Any]) -> dict[str, Any]:
    """Constructor keywords of one trial from its six genes, as the GA target makes them.

    :param params: ``trial.params``: the six genes by name
    """
    # Optuna's stepped floats carry rounding noise (0.30000000000000004); the GA's levels are exact decimals.
    return sb3_keywords({name: round(float(value), 6) for name, value in params.items()})


def sample_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]) -> dict[str, Any]:
    """Draw the six genes on ga-tune's grid and return the trial's constructor keywords.

    :param trial: the Optuna trial
    :param n_actions: the action dimension (rl-zoo3 passes it for action noise; ``noise_eps`` covers that here)
    :param n_envs: the number of training envs (unused: the budget is the config's)
    :param additional_args: rl-zoo3's HER details (unused: the GA does not tune HER either)
    """
    params = {}
    for gene in paper_space().genes:
        if not isinstance(gene, FloatGene):
            raise TypeError(f"gene {gene.name!r} of ga-tune's ddpg_her space is {gene.kind}, the sampler takes floats")
        params[gene.name] = trial.suggest_float(gene.name, gene.low, gene.high, step=gene.step)
    return convert_params(params)


SAMPLERS: dict[str, Callable[..., dict[str, Any]]] = {"aacher": sample_params, "ddpg_her": sample_params}
CONVERTERS: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {"aacher": convert_params, "ddpg_her": convert_params}
