"""The ``aacher`` target: the GA+DDPG+HER search over AACHER (D actors, P critics; :class:`sb3_aacher.AACHER`).

The six genes of ``ddpg_her`` (same names, ranges and conventions), plus ``n_actors`` and ``n_critics``: fixed
with ``--n-actors 10`` or tuned over a range with ``--n-actors 1:20`` (an integer gene appended to the
chromosome). ``--action-l2`` and ``--clip-return`` are passed through.
"""

from __future__ import annotations

from typing import Any

from ga_tune.errors import ConfigError
from ga_tune.space import IntGene, SearchSpace
from ga_tune.targets.base import Params, TargetSpec
from ga_tune.targets.ddpg_her import DEFAULTS, paper_space, sb3_keywords
from ga_tune.targets.rl import (
    RL_PRELOAD,
    RLSettings,
    add_rl_arguments,
    is_goal_env,
    make_envs,
    merged,
    off_policy_keywords,
    run_epochs,
    start_worker_torch,
    zoo_common,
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
    parser.add_argument("--n-actors", default="10", help="actors D: a count (fixed) or LOW:HIGH (tuned) (default 10)")
    parser.add_argument("--n-critics", default="10", help="critics P: a count (fixed) or LOW:HIGH (tuned) (default 10)")
    parser.add_argument("--action-l2", type=float, default=1.0, help="L2 penalty on the actions (default 1.0)")
    parser.add_argument("--clip-return", action="store_true", help="clip the TD target to [-1/(1-gamma), 0]")


class AACHERFitness:
    """``1 / epochs to target`` of AACHER with the given hyperparameters."""

    def __init__(
        self, settings: RLSettings, *, n_actors: int | tuple, n_critics: int | tuple, action_l2: float, clip_return: bool
    ):
        self.settings = settings
        self.n_actors, self.n_critics = n_actors, n_critics
        self.action_l2, self.clip_return = action_l2, clip_return

    def _ensemble(self, params: Params) -> dict[str, int]:
        return {
            "n_actors": int(params["n_actors"]) if isinstance(self.n_actors, tuple) else self.n_actors,
            "n_critics": int(params["n_critics"]) if isinstance(self.n_critics, tuple) else self.n_critics,
        }

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]:
        start_worker_torch()
        from sb3_aacher import AACHER

        env, eval_env = make_envs(self.settings, seed, normalize=True)
        her = is_goal_env(env)
        model = AACHER(
            "MultiInputPolicy" if her else "MlpPolicy",
            env,
            action_l2=self.action_l2,
            clip_return=self.clip_return,
            policy_kwargs={"net_arch": list(self.settings.net_arch), "layer_norm": False},
            seed=seed,
            device=self.settings.device,
            **off_policy_keywords(self.settings, her),
            **self._ensemble(params),
            **sb3_keywords(merged(params, DEFAULTS)),
        )
        try:
            return run_epochs(model, eval_env, self.settings)
        finally:
            env.close()
            eval_env.close()

    def best_config(self, params: Params) -> dict[str, Any]:
        """rl-zoo3 hyperparameters for ``sb3_aacher.AACHER``."""
        config = zoo_common(self.settings, her=True)
        config.update(sb3_keywords(merged(params, DEFAULTS)))
        config.update(self._ensemble(params), action_l2=self.action_l2, clip_return=self.clip_return)
        config["policy_kwargs"] = f"dict(net_arch={list(self.settings.net_arch)}, layer_norm=False)"
        return {self.settings.env: config}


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
    )


def _default_space(**options: Any) -> SearchSpace:
    genes = list(paper_space().genes)
    for name, count in zip(("n_actors", "n_critics"), _options(options)):
        if isinstance(count, tuple):
            genes.append(IntGene(name, *count))
    return SearchSpace(genes)


TARGET = TargetSpec(
    name="aacher",
    summary="the GA+DDPG+HER search over AACHER (multi-actor multi-critic DDPG + HER); needs --env",
    make=_make,
    add_arguments=_add_arguments,
    default_space=_default_space,
    preload=RL_PRELOAD + ("sb3_aacher",),
)
