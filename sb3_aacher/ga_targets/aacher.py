"""The ``aacher`` target: the GA+DDPG+HER search over AACHER (D actors, P critics; :class:`sb3_aacher.AACHER`).

The six genes of ``ddpg_her`` (same names, ranges and conventions), plus ``n_actors`` and ``n_critics``: fixed
with ``--n-actors 10`` or tuned over a range with ``--n-actors 1:20`` (an integer gene appended to the
chromosome). ``--action-l2``, ``--clip-return`` and ``--layer-norm`` are passed through.

A user ``--space`` may also tune what flags fix, as integer genes of the same names (:data:`FLAG_GENES`):
``n_actors``, ``n_critics``, ``batch_size``, ``n_batches`` (gradient steps per cycle: the update-to-data ratio) and
the switches ``layer_norm`` and ``clip_return`` (0 or 1, the bounded target). A gene wins over its flag, and a gene
of any other name is an error.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from ga_tune.errors import ConfigError
from ga_tune.space import IntGene, SearchSpace
from ga_tune.targets.base import Params, TargetSpec, require_known_genes
from sb3_aacher.ga_targets.ddpg_her import DEFAULTS, GENES, paper_space, sb3_keywords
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


def parse_count(name: str, value: Any) -> int | tuple[int, int]:
    """``"10"`` -> 10 (fixed); ``"1:20"`` -> (1, 20) (tuned)."""
    text = str(value)
    try:
        if ":" in text:
            low, high = (int(part) for part in text.split(":"))
            if not 1 <= low < high:
                raise ValueError
            return low, high
        count = int(text)
        if count < 1:
            raise ValueError
        return count
    except ValueError:
        raise ConfigError(f"--{name.replace('_', '-')}={value!r} must be a count >= 1 (fixed) or LOW:HIGH (tuned)") from None


def _add_arguments(parser: Any) -> None:
    add_rl_arguments(parser)
    add_schedule_argument(parser)
    parser.add_argument("--n-actors", default="10", help="actors D: a count (fixed) or LOW:HIGH (tuned) (default 10)")
    parser.add_argument("--n-critics", default="10", help="critics P: a count (fixed) or LOW:HIGH (tuned) (default 10)")
    parser.add_argument("--action-l2", type=float, default=1.0, help="L2 penalty on the actions (default 1.0)")
    parser.add_argument("--clip-return", action="store_true", help="clip the TD target to [-1/(1-gamma), 0]")
    parser.add_argument("--layer-norm", action="store_true", help="layer norm in the actors and critics")


#: integer genes a user --space may add to the six, each overriding the flag of its name, with its lowest valid value
FLAG_GENES = {"n_actors": 1, "n_critics": 1, "batch_size": 1, "n_batches": 0, "layer_norm": 0, "clip_return": 0}
SWITCHES = ("layer_norm", "clip_return")


class AACHERFitness:
    """``1 / epochs to target`` of AACHER with the given hyperparameters."""

    def __init__(
        self,
        settings: RLSettings,
        *,
        n_actors: int | tuple,
        n_critics: int | tuple,
        action_l2: float,
        clip_return: bool,
        layer_norm: bool = False,
    ):
        self.settings = settings
        self.n_actors, self.n_critics = n_actors, n_critics
        self.action_l2, self.clip_return, self.layer_norm = action_l2, clip_return, layer_norm

    def _choices(self, params: Params) -> tuple[RLSettings, dict[str, Any]]:
        """The settings and AACHER keywords of one candidate: its genes where it has them, else the flags."""
        settings = self.settings
        if "batch_size" in params:
            settings = replace(settings, batch_size=int(params["batch_size"]))
        if "n_batches" in params:
            settings = replace(settings, n_batches=int(params["n_batches"]))
        choices: dict[str, Any] = {}
        for name, flag in (("n_actors", self.n_actors), ("n_critics", self.n_critics)):
            if name in params:
                choices[name] = int(params[name])
            elif isinstance(flag, tuple):
                raise ConfigError(
                    f"--{name.replace('_', '-')}={flag[0]}:{flag[1]} tunes {name}, but the candidate has no such gene"
                )
            else:
                choices[name] = flag
        for name in SWITCHES:
            choices[name] = bool(params[name]) if name in params else getattr(self, name)
        return settings, choices

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]:
        start_worker_torch()
        from sb3_aacher import AACHER
        from sb3_aacher.experiment import is_goal_env

        settings, choices = self._choices(params)

        def make_model(env: Any) -> AACHER:
            her = is_goal_env(env)
            return AACHER(
                "MultiInputPolicy" if her else "MlpPolicy",
                env,
                n_actors=choices["n_actors"],
                n_critics=choices["n_critics"],
                action_l2=self.action_l2,
                clip_return=choices["clip_return"],
                policy_kwargs=policy_keywords(settings, layer_norm=choices["layer_norm"]),
                seed=seed,
                device=settings.device,
                **off_policy_keywords(settings, her, fast_her=True),
                **schedule_keywords(settings),
                **sb3_keywords(merged(params, DEFAULTS)),
            )

        return run_fitness(make_model, settings, seed)

    def best_config(self, params: Params) -> dict[str, Any]:
        """rl-zoo3 hyperparameters for ``sb3_aacher.AACHER``."""
        settings, choices = self._choices(params)
        config = zoo_common(settings, her=True, fast_her=True)
        config.update(sb3_keywords(merged(params, DEFAULTS)))
        config.update(
            n_actors=choices["n_actors"],
            n_critics=choices["n_critics"],
            action_l2=self.action_l2,
            clip_return=choices["clip_return"],
        )
        config["policy_kwargs"] = zoo_dict(policy_keywords(settings, layer_norm=choices["layer_norm"]))
        return {settings.env: config}


def _options(options: dict[str, Any]) -> tuple[int | tuple, int | tuple]:
    return parse_count("n_actors", options["n_actors"]), parse_count("n_critics", options["n_critics"])


def _make(**options: Any) -> AACHERFitness:
    n_actors, n_critics = _options(options)
    return AACHERFitness(
        RLSettings.from_options(options, "aacher"),
        n_actors=n_actors,
        n_critics=n_critics,
        action_l2=options["action_l2"],
        clip_return=options["clip_return"],
        layer_norm=options["layer_norm"],
    )


def _default_space(**options: Any) -> SearchSpace:
    genes = list(paper_space().genes)
    for name, count in zip(("n_actors", "n_critics"), _options(options)):
        if isinstance(count, tuple):
            genes.append(IntGene(name, *count))
    return SearchSpace(genes)


def _check_space(space: SearchSpace, **options: Any) -> None:
    """Genes of known names only; the flag genes integers at or above their lowest valid value (switches 0 or 1);
    and a gene for every count flag given as a range."""
    require_known_genes(space, (*GENES, *FLAG_GENES), "aacher")
    for gene in space.genes:
        if gene.name not in FLAG_GENES:
            continue
        low, high = gene.value(0), gene.value(gene.n_levels - 1)
        if not isinstance(gene, IntGene) or low < FLAG_GENES[gene.name] or (gene.name in SWITCHES and high > 1):
            bounds = "0 or 1" if gene.name in SWITCHES else f"an integer >= {FLAG_GENES[gene.name]}"
            raise ConfigError(
                f"gene {gene.name!r} ({gene.kind}, {low} to {high}) must be an int gene whose values are {bounds}"
            )
    for name, count in zip(("n_actors", "n_critics"), _options(options)):
        if isinstance(count, tuple) and name not in space.names:
            raise ConfigError(
                f"--{name.replace('_', '-')}={count[0]}:{count[1]} tunes {name}, but the --space has no {name} gene: add "
                f"'{name}: {{type: int, low: {count[0]}, high: {count[1]}}}' to it, or give a count"
            )


TARGET = TargetSpec(
    name="aacher",
    summary="the GA+DDPG+HER search over AACHER (multi-actor multi-critic DDPG + HER); needs --env",
    make=_make,
    add_arguments=_add_arguments,
    default_space=_default_space,
    check_space=_check_space,
    preload=RL_PRELOAD + ("sb3_aacher",),
)
