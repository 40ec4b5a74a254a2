"""The ``ddpg_her`` target: GA+DDPG+HER, baselines' DDPG+HER (:class:`sb3_aacher.presets.BaselinesDDPG`) with HER.

The six genes of the dissertation's section 3.5 (Table 3.1), in chromosome order, each in [0, 1] with step 0.001:
``polyak`` (baselines convention; SB3's ``tau = 1 - polyak``), ``gamma``, ``critic_lr``, ``actor_lr``,
``random_eps`` (probability of a uniformly random action) and ``noise_eps`` (std of the Gaussian action noise in the
scaled action space). Genes left out of a user ``--space`` keep the baselines values
(:data:`sb3_aacher.presets.BASELINES_DDPG_HER`), and a gene of another name is an error. The model is
:class:`sb3_aacher.presets.BaselinesDDPG`, which keeps separate actor and critic learning rates and has baselines' L2
penalty on actions and clipped target.
"""

from __future__ import annotations

from typing import Any

from ga_tune.space import FloatGene, SearchSpace
from ga_tune.targets.base import Params, TargetSpec, require_known_genes
from sb3_aacher.ga_targets.rl import (
    RL_PRELOAD,
    RLSettings,
    add_rl_arguments,
    add_schedule_argument,
    merged,
    off_policy_keywords,
    policy_keywords,
    run_fitness,
    schedule_keywords,
    start_worker_torch,
    zoo_common,
    zoo_dict,
)

GENES = ("polyak", "gamma", "critic_lr", "actor_lr", "random_eps", "noise_eps")

#: baselines' values of the six genes
DEFAULTS = {"polyak": 0.95, "gamma": 0.98, "critic_lr": 0.001, "actor_lr": 0.001, "random_eps": 0.3, "noise_eps": 0.2}


def paper_space() -> SearchSpace:
    """The six hyperparameters in [0, 1] with three decimals."""
    return SearchSpace(FloatGene(name, 0.0, 1.0, 0.001) for name in GENES)


def sb3_keywords(params: dict[str, Any]) -> dict[str, Any]:
    """The six genes as SB3 keywords: baselines' polyak p becomes ``tau = 1 - p``."""
    return {
        "tau": round(1.0 - params["polyak"], 6),
        "gamma": params["gamma"],
        "learning_rate": params["actor_lr"],
        "actor_learning_rate": params["actor_lr"],
        "critic_learning_rate": params["critic_lr"],
        "random_eps": params["random_eps"],
        "noise_eps": params["noise_eps"],
    }


class DDPGHERFitness:
    """``1 / epochs to target`` of DDPG+HER with the given hyperparameters (see :mod:`sb3_aacher.ga_targets.rl`)."""

    def __init__(self, settings: RLSettings) -> None:
        self.settings = settings

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]:
        start_worker_torch()
        from sb3_aacher.experiment import is_goal_env
        from sb3_aacher.presets import BaselinesDDPG

        def make_model(env: Any) -> BaselinesDDPG:
            her = is_goal_env(env)
            return BaselinesDDPG(
                "MultiInputPolicy" if her else "MlpPolicy",
                env,
                policy_kwargs=policy_keywords(self.settings),
                seed=seed,
                device=self.settings.device,
                **off_policy_keywords(self.settings, her, fast_her=True),
                **schedule_keywords(self.settings),
                **sb3_keywords(merged(params, DEFAULTS)),
            )

        return run_fitness(make_model, self.settings, seed)

    def best_config(self, params: Params) -> dict[str, Any]:
        """rl-zoo3 hyperparameters (algorithm class: :class:`sb3_aacher.presets.BaselinesDDPG`)."""
        config = zoo_common(self.settings, her=True, fast_her=True)
        config.update(sb3_keywords(merged(params, DEFAULTS)))
        config["policy_kwargs"] = zoo_dict(policy_keywords(self.settings))
        return {self.settings.env: config}


def _add_arguments(parser: Any) -> None:
    add_rl_arguments(parser)
    add_schedule_argument(parser)


def _make(**options: Any) -> DDPGHERFitness:
    return DDPGHERFitness(RLSettings.from_options(options, "ddpg_her"))


TARGET = TargetSpec(
    name="ddpg_her",
    summary="GA+DDPG+HER: baselines DDPG + HER, fitness 1 / epochs to a success rate of 0.85; needs --env",
    make=_make,
    add_arguments=_add_arguments,
    default_space=lambda **options: paper_space(),
    check_space=lambda space, **options: require_known_genes(space, GENES, "ddpg_her"),
    preload=RL_PRELOAD + ("sb3_aacher.presets",),
)
