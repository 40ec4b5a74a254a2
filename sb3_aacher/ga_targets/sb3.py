"""The ``sb3`` target: any SB3 or sb3-contrib algorithm by name, over a search space the user gives.

Genes are SB3 constructor keywords (``learning_rate``, ``gamma``, ``tau``, ``ent_coef``...), plus ``random_eps`` and
``noise_eps`` for off-policy algorithms, which run with the baselines exploration
(:func:`sb3_aacher.exploration.with_random_actions`). ``--hyperparams FILE`` gives fixed keywords (a YAML mapping;
``policy_kwargs`` as a mapping). Goal-conditioned envs get ``HerReplayBuffer`` for off-policy algorithms.
On-policy algorithms (PPO, A2C) train in epochs of a fixed number of env steps (see :mod:`sb3_aacher.epochs`).
"""

from __future__ import annotations

import inspect
from typing import Any

from ga_tune.config import read_yaml
from ga_tune.errors import ConfigError
from ga_tune.space import SearchSpace
from ga_tune.targets.base import Params, TargetSpec, require_known_genes
from sb3_aacher.ga_targets.rl import (
    RL_PRELOAD,
    RLSettings,
    add_rl_arguments,
    off_policy_keywords,
    run_fitness,
    start_worker_torch,
    zoo_common,
    zoo_dict,
)


def find_algorithm(name: str) -> type:
    """The class called ``name`` (any case) in ``stable_baselines3`` or ``sb3_contrib``."""
    import stable_baselines3

    modules = [stable_baselines3]
    try:
        import sb3_contrib

        modules.append(sb3_contrib)
    except ImportError:
        pass
    for module in modules:
        for attribute in getattr(module, "__all__", dir(module)):
            if attribute.lower() == name.lower() and isinstance(getattr(module, attribute), type):
                return getattr(module, attribute)
    known = sorted(a.lower() for m in modules for a in getattr(m, "__all__", []) if a.isupper())
    raise ConfigError(f"unknown --algo {name!r}; SB3 / sb3-contrib algorithms: {', '.join(known)}")


def _add_arguments(parser: Any) -> None:
    add_rl_arguments(parser)
    parser.add_argument("--algo", default=None, help="SB3 or sb3-contrib algorithm, e.g. td3, sac, tqc, ppo (required)")
    parser.add_argument("--hyperparams", default=None, help="YAML file of fixed constructor keywords for --algo")
    parser.add_argument("--no-normalize", action="store_true", help="do not normalise observations (VecNormalize)")


class SB3Fitness:
    """``1 / epochs to target`` of ``algo`` with the fixed keywords ``hyperparams`` and the decoded genes."""

    def __init__(self, settings: RLSettings, *, algo: str, hyperparams: dict[str, Any], normalize: bool) -> None:
        self.settings, self.algo, self.hyperparams, self.normalize = settings, algo, hyperparams, normalize

    def _algorithm(self) -> tuple[type, bool]:
        from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

        from sb3_aacher.exploration import with_random_actions

        algorithm = find_algorithm(self.algo)
        off_policy = issubclass(algorithm, OffPolicyAlgorithm)
        return (with_random_actions(algorithm) if off_policy else algorithm), off_policy

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]:
        start_worker_torch()
        from sb3_aacher.experiment import is_goal_env

        algorithm, off_policy = self._algorithm()

        def make_model(env: Any) -> Any:
            her = is_goal_env(env)
            keywords: dict[str, Any] = {"policy_kwargs": {"net_arch": list(self.settings.net_arch)}}
            if off_policy:
                keywords.update(off_policy_keywords(self.settings, her))
            keywords.update(self.hyperparams)
            keywords.update(params)
            return algorithm(
                "MultiInputPolicy" if her else "MlpPolicy", env, seed=seed, device=self.settings.device, **keywords
            )

        return run_fitness(make_model, self.settings, seed, normalize=self.normalize)

    def best_config(self, params: Params) -> dict[str, Any]:
        algorithm, off_policy = self._algorithm()
        config = zoo_common(self.settings, her=off_policy)
        if not off_policy:
            for key in (
                "buffer_size",
                "learning_starts",
                "train_freq",
                "gradient_steps",
                "replay_buffer_class",
                "replay_buffer_kwargs",
            ):
                config.pop(key, None)
        if not self.normalize:
            config.pop("normalize")
        config.update(self.hyperparams)
        config.update(params)
        config.setdefault("policy_kwargs", f"dict(net_arch={list(self.settings.net_arch)})")
        if isinstance(config["policy_kwargs"], dict):
            config["policy_kwargs"] = zoo_dict(config["policy_kwargs"])
        return {self.settings.env: config}


def _make(**options: Any) -> SB3Fitness:
    if not options["algo"]:
        raise ConfigError("--target sb3 needs --algo, e.g. --algo tqc")
    hyperparams = {} if options["hyperparams"] is None else read_yaml(options["hyperparams"])
    if not isinstance(hyperparams, dict):
        raise ConfigError(f"--hyperparams {options['hyperparams']!r} must hold a mapping of SB3 keywords")
    known = algorithm_keywords(options["algo"])  # fails now on a typo in --algo
    unknown = sorted(set(hyperparams) - set(known))
    if unknown:
        raise ConfigError(
            f"--hyperparams {options['hyperparams']!r}: {unknown} are not keywords of {options['algo']}; "
            f"its keywords: {', '.join(known)}"
        )
    return SB3Fitness(
        RLSettings.from_options(options, "sb3"),
        algo=options["algo"],
        hyperparams=hyperparams,
        normalize=not options["no_normalize"],
    )


#: constructor parameters the target sets itself, never from a gene
NOT_GENES = ("self", "policy", "env", "seed", "device", "_init_setup_model")


def algorithm_keywords(name: str) -> list[str]:
    """The constructor keywords of the algorithm ``name`` a gene or ``--hyperparams`` may set, plus the exploration
    ones of an off-policy algorithm."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    algorithm = find_algorithm(name)
    known = [keyword for keyword in inspect.signature(algorithm).parameters if keyword not in NOT_GENES]
    return known + ["random_eps", "noise_eps"] if issubclass(algorithm, OffPolicyAlgorithm) else known


def _check_space(space: SearchSpace, **options: Any) -> None:
    require_known_genes(space, algorithm_keywords(options["algo"]), f"sb3 --algo {options['algo']}")


TARGET = TargetSpec(
    name="sb3",
    summary="any SB3 / sb3-contrib algorithm (--algo) over a search space you give (--space); needs --env",
    make=_make,
    add_arguments=_add_arguments,
    check_space=_check_space,
    preload=RL_PRELOAD + ("sb3_aacher.exploration",),
)
