"""What the RL targets share: their flags, the env, the epoch schedule and the fitness ``1 / epochs to target``.

Fitness (the dissertation's section 3.5): train epoch by epoch (:func:`sb3_aacher.epochs.train_epochs`) until the test success
rate has been ``>= threshold`` for ``consecutive`` epochs; the fitness is ``1 / that epoch``. A run that never gets
there within ``max_epochs`` scores ``unreached_fitness``: 0 by default, or ``1/max_epochs`` as in the authors' code
(which cannot tell "reached at the last epoch" from "never reached"). Metrics keep the whole curve: success rate,
test reward, env steps over all envs, wall time and mean Q per epoch.

Training schedule (``--schedule`` of ``ddpg_her`` and ``aacher``): ``authors`` (the default) is the authors'
baselines code: the targets are Polyak-updated once per cycle, after its ``n_batches`` gradient steps (so the
``polyak`` gene is their per-cycle polyak), both gradients come from the networks before either step, the weights are
Xavier-uniform with zero biases, and the normaliser is baselines' (raw observations clipped to 200, std floored at
0.01). ``per-step`` is SB3's: ``tau = 1 - polyak`` after every gradient step.

torch, SB3 and the envs are imported inside the calls only, never when ``ga-tune`` starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ga_tune.errors import ConfigError
from ga_tune.targets.base import Params

#: what the forkserver imports once for the RL targets
RL_PRELOAD = ("torch", "stable_baselines3", "gymnasium", "gymnasium_robotics", "sb3_aacher.epochs", "sb3_aacher.experiment")

HER_REPLAY_KWARGS = {"goal_selection_strategy": "future", "n_sampled_goal": 4}

#: ``--schedule`` choices
SCHEDULES = ("authors", "per-step")


def add_rl_arguments(parser: Any) -> None:
    """The flags every RL target has."""
    parser.add_argument("--env", default=None, help="gymnasium env id, e.g. FetchReach-v4 (required)")
    parser.add_argument(
        "--env-module",
        action="append",
        default=[],
        help="module to import so that it registers --env (repeatable); gymnasium_robotics is imported when installed",
    )
    parser.add_argument(
        "--n-envs", type=int, default=1, help="parallel envs per evaluation, the baselines 'workers' (default 1)"
    )
    parser.add_argument("--max-epochs", type=int, default=50, help="epochs before a run counts as unreached (default 50)")
    parser.add_argument("--n-cycles", type=int, default=None, help="cycles per epoch (default: 10 for *Reach*, else 50)")
    parser.add_argument("--episodes-per-cycle", type=int, default=2, help="episodes per env per cycle (default 2)")
    parser.add_argument("--n-batches", type=int, default=40, help="gradient steps per cycle (default 40)")
    parser.add_argument("--batch-size", type=int, default=256, help="minibatch size (default 256)")
    parser.add_argument("--buffer-size", type=int, default=1_000_000, help="replay buffer size (default 1e6)")
    parser.add_argument("--n-test-episodes", type=int, default=10, help="deterministic test episodes per epoch (default 10)")
    parser.add_argument("--threshold", type=float, default=0.85, help="test success rate to reach (default 0.85)")
    parser.add_argument("--consecutive", type=int, default=1, help="epochs in a row at the threshold (default 1)")
    parser.add_argument(
        "--unreached-fitness",
        default="0",
        help="fitness of a run that never reaches the threshold: a number or '1/max_epochs' (default 0)",
    )
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256, 256], help="hidden layers (default 256 256 256)")
    parser.add_argument("--device", default="cpu", help="torch device of each evaluation (default cpu)")


def add_schedule_argument(parser: Any) -> None:
    """``--schedule``, for the targets that build DDPG+HER themselves (``ddpg_her``, ``aacher``)."""
    parser.add_argument(
        "--schedule",
        default="authors",
        choices=SCHEDULES,
        help="authors: one target update per cycle (polyak per cycle), simultaneous gradients, Xavier init, baselines' "
        "normaliser; per-step: SB3's target update after every gradient step (default authors)",
    )


@dataclass(frozen=True)
class RLSettings:
    """The RL options, validated (picklable; travels to the workers inside the target)."""

    env: str
    env_module: tuple[str, ...] = ()
    n_envs: int = 1
    max_epochs: int = 50
    n_cycles: int | None = None
    episodes_per_cycle: int = 2
    n_batches: int = 40
    batch_size: int = 256
    buffer_size: int = 1_000_000
    n_test_episodes: int = 10
    threshold: float = 0.85
    consecutive: int = 1
    unreached_fitness: float | str = 0.0
    net_arch: tuple[int, ...] = (256, 256, 256)
    device: str = "cpu"
    schedule: str = "per-step"

    @classmethod
    def from_options(cls, options: dict[str, Any], target: str) -> RLSettings:
        if not options.get("env"):
            raise ConfigError(f"--target {target} needs --env, e.g. --env FetchReach-v4")
        settings = cls(
            env=options["env"],
            env_module=tuple(options["env_module"] or ()),
            n_envs=options["n_envs"],
            max_epochs=options["max_epochs"],
            n_cycles=options["n_cycles"],
            episodes_per_cycle=options["episodes_per_cycle"],
            n_batches=options["n_batches"],
            batch_size=options["batch_size"],
            buffer_size=options["buffer_size"],
            n_test_episodes=options["n_test_episodes"],
            threshold=options["threshold"],
            consecutive=options["consecutive"],
            unreached_fitness=_unreached(options["unreached_fitness"]),
            net_arch=tuple(options["net_arch"]),
            device=options["device"],
            schedule=options.get("schedule", "per-step"),  # the sb3 target has no --schedule: SB3's own
        )
        for name in (
            "n_envs",
            "max_epochs",
            "episodes_per_cycle",
            "batch_size",
            "buffer_size",
            "n_test_episodes",
            "consecutive",
        ):
            if getattr(settings, name) < 1:
                raise ConfigError(f"{name}={getattr(settings, name)} must be >= 1")
        if settings.n_cycles is not None and settings.n_cycles < 1:
            raise ConfigError(f"n_cycles={settings.n_cycles} must be >= 1")
        if settings.n_batches < 0:
            raise ConfigError(f"n_batches={settings.n_batches} must be >= 0")
        if settings.schedule not in SCHEDULES:
            raise ConfigError(f"schedule={settings.schedule!r} must be one of {', '.join(SCHEDULES)}")
        if not 0.0 < settings.threshold <= 1.0:
            raise ConfigError(f"threshold={settings.threshold} must be a success rate in (0, 1]")
        return settings

    @property
    def cycles(self) -> int:
        from sb3_aacher.epochs import default_n_cycles

        return self.n_cycles or default_n_cycles(self.env)

    @property
    def authors(self) -> bool:
        return self.schedule == "authors"

    def unreached(self) -> float:
        return 1.0 / self.max_epochs if self.unreached_fitness == "1/max_epochs" else float(self.unreached_fitness)


def _unreached(value: Any) -> float | str:
    if str(value).replace(" ", "") == "1/max_epochs":
        return "1/max_epochs"
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"unreached_fitness={value!r} must be a number or '1/max_epochs'") from None


def normalizer(settings: RLSettings) -> dict[str, Any]:
    """The ``GoalVecNormalize`` keywords of the ``--schedule``: baselines' clip to +-5, and for ``authors`` its raw
    clip to 200 and std floor of 0.01."""
    from sb3_aacher.common.normalize import AUTHORS_NORMALIZER
    from sb3_aacher.presets import BASELINES_NORMALIZE

    return {**BASELINES_NORMALIZE, **(AUTHORS_NORMALIZER if settings.authors else {})}


def run_fitness(make_model: Any, settings: RLSettings, seed: int, *, normalize: bool = True) -> tuple[float, dict[str, Any]]:
    """Train ``make_model(env)`` (:func:`sb3_aacher.experiment.run_experiment`) until the target is reached or
    ``max_epochs``; return (fitness, metrics)."""
    from sb3_aacher.epochs import EpochSchedule
    from sb3_aacher.experiment import run_experiment

    schedule = EpochSchedule(
        n_epochs=settings.max_epochs,
        n_cycles=settings.cycles,
        episodes_per_cycle=settings.episodes_per_cycle,
        n_batches=settings.n_batches,
        n_test_episodes=settings.n_test_episodes,
    )
    metrics = run_experiment(
        make_model,
        settings.env,
        seed=seed,
        n_envs=settings.n_envs,
        schedule=schedule,
        normalize=normalizer(settings) if normalize else None,
        env_modules=settings.env_module,
        threshold=settings.threshold,
        consecutive=settings.consecutive,
    )
    epochs = metrics["epochs_to_target"]
    return (1.0 / epochs if epochs is not None else settings.unreached()), metrics


def off_policy_keywords(settings: RLSettings, her: bool, *, fast_her: bool = False) -> dict[str, Any]:
    """Constructor keywords every off-policy RL target shares: replay buffer (HER for goal envs), batch, no warm-up.

    :param fast_her: :class:`sb3_aacher.FastHerReplayBuffer` (the same batches, faster; ``best.yaml`` then needs
        ``aacher-zoo``) instead of SB3's ``HerReplayBuffer``
    """
    from stable_baselines3 import HerReplayBuffer

    from sb3_aacher import FastHerReplayBuffer

    her_buffer: type = FastHerReplayBuffer if fast_her else HerReplayBuffer

    keywords: dict[str, Any] = {"buffer_size": settings.buffer_size, "batch_size": settings.batch_size, "learning_starts": 0}
    if her:
        keywords.update(replay_buffer_class=her_buffer, replay_buffer_kwargs=dict(HER_REPLAY_KWARGS))
    return keywords


def schedule_keywords(settings: RLSettings) -> dict[str, Any]:
    """The AACHER keywords of the ``--schedule`` (``policy_kwargs`` apart: :func:`policy_keywords`)."""
    from sb3_aacher.presets import authors_schedule

    return authors_schedule(settings.n_batches) if settings.authors else {}


def policy_keywords(settings: RLSettings, **extra: Any) -> dict[str, Any]:
    """``policy_kwargs``: the network, ``extra`` and the ``--schedule``'s initialisation."""
    from sb3_aacher.presets import AUTHORS_POLICY_KWARGS

    return {"net_arch": list(settings.net_arch), **extra, **(AUTHORS_POLICY_KWARGS if settings.authors else {})}


def start_worker_torch() -> None:
    """One torch thread per evaluation (or ``OMP_NUM_THREADS``): on a small machine, oversubscribed threads collapse
    throughput."""
    from sb3_aacher.common.threads import set_torch_threads

    set_torch_threads()


def zoo_common(settings: RLSettings, her: bool, *, fast_her: bool = False) -> dict[str, Any]:
    """The rl-zoo3 keys every RL target writes to ``best.yaml`` (episode length T from the env spec)."""
    import gymnasium as gym

    from sb3_aacher.experiment import register_envs

    register_envs(settings.env_module)
    horizon = gym.spec(settings.env).max_episode_steps or 0
    steps_per_cycle = settings.episodes_per_cycle * horizon
    config: dict[str, Any] = {
        "n_timesteps": settings.max_epochs * settings.cycles * steps_per_cycle * settings.n_envs,
        "policy": "MultiInputPolicy" if her else "MlpPolicy",
        "n_envs": settings.n_envs,
        "buffer_size": settings.buffer_size,
        "batch_size": settings.batch_size,
        "learning_starts": 0,
        "train_freq": [steps_per_cycle, "step"],
        "gradient_steps": settings.n_batches,
        "normalize": "dict(norm_obs=True, norm_reward=False, clip_obs=5.0"
        + (", raw_clip_obs=200.0, std_eps=0.01)" if settings.authors else ")"),
        **schedule_keywords(settings),
    }
    if her:
        config["replay_buffer_class"] = "FastHerReplayBuffer" if fast_her else "HerReplayBuffer"
        config["replay_buffer_kwargs"] = "dict(goal_selection_strategy='future', n_sampled_goal=4)"
    return config


def zoo_dict(keywords: dict[str, Any]) -> str:
    """``{"a": 1, "b": "x"}`` -> ``"dict(a=1, b='x')"``, rl-zoo3's form of a dict in its YAML."""
    return "dict(" + ", ".join(f"{key}={value!r}" for key, value in keywords.items()) + ")"


def merged(params: Params, defaults: dict[str, Any]) -> dict[str, Any]:
    """``defaults`` overridden by the decoded genes (a user space may tune only some of them)."""
    return {**defaults, **params}
