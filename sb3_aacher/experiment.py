"""One RL experiment: build the envs and the model, train epoch by epoch, test, and return the curves.

Everything that trains a model for a measurement goes through here: the GA targets (:mod:`sb3_aacher.ga_targets`)
and the reproduction scripts (``benchmarks/reproduce/``). :func:`run_experiment` is the whole sequence, top to bottom:

1. register the envs (gymnasium-robotics' Fetch tasks, :mod:`aubo_envs`, and any modules the caller names);
2. make the training VecEnv with ``n_envs`` copies seeded ``seed`` (wrapped in
   :class:`~sb3_aacher.common.normalize.GoalVecNormalize` unless ``normalize`` is ``None``) and a one-env test VecEnv
   seeded ``seed + TEST_SEED_OFFSET``;
3. build the model with the caller's factory and train it by epochs (:func:`sb3_aacher.epochs.train_epochs`),
   stopping at the first epoch whose test success rate reaches ``threshold`` if ``stop_at_threshold``;
4. optionally test ``final_test_episodes`` more episodes, beside the do-nothing policy on the very same episodes;
5. close both envs, whatever happened.

:class:`RunSpec` is one such experiment as data (algorithm, env, schedule, hyperparameters): picklable, hashable into
a resume key, and a ga_tune target ``(params, seed) -> (fitness, metrics)``, so any ga_tune executor (processes, Dask)
runs its seeds. The do-nothing floor (:func:`zero_action_floor`, :func:`final_test`) is what a success rate must beat
to mean anything on the tasks where the goal is often already reached at the start.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import json
import re
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: a run with seed ``s`` tests on an env seeded ``s + TEST_SEED_OFFSET``
TEST_SEED_OFFSET = 10_000

#: algorithm names a :class:`RunSpec` accepts
ALGORITHMS = ("baselines_ddpg", "aacher", "ddpg", "tqc", "ppo", "a2c")

#: the off-policy ones, which get the HER buffer on goal envs
OFF_POLICY = ("baselines_ddpg", "aacher", "ddpg", "tqc")

# RunSpec fields that say where and how often a run checkpoints, not what it computes: not part of its key
_CHECKPOINT_FIELDS = ("checkpoint_dir", "checkpoint_interval")

# RunSpec fields added after results were recorded, with the default that the older runs had: hashed only away from it
_LATER_FIELDS = {"normalize": True, "normalize_kwargs": None}


def register_envs(modules: Iterable[str] = ()) -> None:
    """Register gymnasium-robotics' tasks (when installed), the Aubo envs, and each module of ``modules``."""
    import gymnasium as gym

    import aubo_envs  # noqa: F401  (registers AuboReach-v0, AuboReachFixed-v0, DoorOpening-v0...)

    try:
        import gymnasium_robotics
    except ImportError:
        pass
    else:
        gym.register_envs(gymnasium_robotics)
    for module in modules:
        importlib.import_module(module)


def is_goal_env(env: Any) -> bool:
    """Whether ``env`` has the goal-conditioned ``Dict`` observation that HER relabels."""
    from gymnasium import spaces

    space = env.observation_space
    return isinstance(space, spaces.Dict) and {"observation", "achieved_goal", "desired_goal"} <= set(space.spaces)


def make_envs(
    env_id: str,
    *,
    n_envs: int,
    seed: int,
    normalize: dict[str, Any] | None,
    env_modules: Iterable[str] = (),
) -> tuple[Any, Any]:
    """The training VecEnv (``n_envs`` copies seeded ``seed``; ``GoalVecNormalize(**normalize)`` unless ``normalize``
    is ``None``) and a one-env test VecEnv seeded ``seed + TEST_SEED_OFFSET``."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_aacher.common.normalize import GoalVecNormalize

    register_envs(env_modules)
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    if normalize is not None:
        env = GoalVecNormalize(env, **normalize)
    return env, make_vec_env(env_id, n_envs=1, seed=seed + TEST_SEED_OFFSET)


def run_experiment(
    make_model: Callable[[Any], Any],
    env_id: str,
    *,
    seed: int,
    n_envs: int,
    schedule: Any,
    normalize: dict[str, Any] | None,
    env_modules: Iterable[str] = (),
    threshold: float | None = None,
    consecutive: int = 1,
    stop_at_threshold: bool = True,
    final_test_episodes: int = 0,
    checkpoint: str | Path | None = None,
    checkpoint_interval: float = 300.0,
) -> dict[str, Any]:
    """Train and test one model; return its metrics.

    :param make_model: ``make_model(env) -> model``, an SB3 model on the training env
    :param env_id: gymnasium id
    :param seed: seeds the training envs; the test env gets ``seed + TEST_SEED_OFFSET``
    :param n_envs: training envs (workers); env steps count over all of them
    :param schedule: an :class:`sb3_aacher.epochs.EpochSchedule`
    :param normalize: ``GoalVecNormalize`` keywords, or ``None`` for no normalisation
    :param env_modules: more modules to import so that they register ``env_id``
    :param threshold: the test success rate whose first epoch is ``epochs_to_target`` (``None``: none)
    :param consecutive: epochs in a row at ``threshold`` that count as reaching it
    :param stop_at_threshold: stop training once the threshold is reached
    :param final_test_episodes: after training, test this many more episodes beside the do-nothing policy
        (:func:`final_test`, under ``metrics["final"]``); 0: none
    :param checkpoint: folder to checkpoint the run in between epochs and to resume it from
    :param checkpoint_interval: seconds of training between two checkpoints
    :return: ``epochs_run``, ``epochs_to_target`` (``None`` if never reached), the per-epoch curves
        (:func:`sb3_aacher.epochs.history_curves`) and, with ``final_test_episodes``, ``final``
    """
    from sb3_aacher.epochs import first_epoch_reaching, history_curves, train_epochs

    def reached(history: list) -> bool:
        rates = [record.success_rate for record in history]
        return threshold is not None and first_epoch_reaching(rates, threshold, consecutive) is not None

    env, eval_env = make_envs(env_id, n_envs=n_envs, seed=seed, normalize=normalize, env_modules=env_modules)
    try:
        model = make_model(env)
        history = train_epochs(
            model,
            eval_env,
            schedule,
            stop=reached if stop_at_threshold else None,
            checkpoint=checkpoint,
            checkpoint_interval=checkpoint_interval,
        )
        curves = history_curves(history)
        metrics: dict[str, Any] = {
            "epochs_run": len(history),
            "epochs_to_target": None if threshold is None else first_epoch_reaching(curves["success"], threshold, consecutive),
            **curves,
        }
        if final_test_episodes:
            metrics["final"] = final_test(model, eval_env, final_test_episodes)
        return metrics
    finally:
        env.close()
        eval_env.close()


@dataclass(frozen=True)
class RunSpec:
    """One setting on one env; ``spec(params, seed)`` trains it with ``seed`` (a ga_tune target, picklable).

    :param setting: the name in the tables, e.g. ``"DDPG+HER"`` or ``"A10C10"``
    :param algo: one of :data:`ALGORITHMS`: ``baselines_ddpg`` (:class:`sb3_aacher.presets.BaselinesDDPG`),
        ``aacher`` (:class:`sb3_aacher.AACHER`), SB3's ``ddpg``, ``ppo``, ``a2c``, or sb3-contrib's ``tqc``
    :param env_id: gymnasium id
    :param schedule: keywords of :class:`sb3_aacher.epochs.EpochSchedule`
    :param hyperparams: model keywords (``replay_buffer_class`` is set from ``her``)
    :param her: relabel with :class:`sb3_aacher.FastHerReplayBuffer` (off-policy algorithms only): SB3's
        ``HerReplayBuffer``'s batches under the same seed, faster (docs/results/her_sampling.md)
    :param n_envs: training envs (workers); env steps are counted over all of them
    :param threshold: stop at the first epoch whose test success rate is ``>= threshold`` (``None``: run all epochs)
    :param final_test_episodes: after training, test this many more episodes (0: none)
    :param action_noise: std of SB3's ``NormalActionNoise`` (for plain SB3 ``ddpg``; ``None``: none)
    :param norm_obs_keys: the observation keys ``VecNormalize`` normalises (``None``: all). With a fixed goal the
        running variance of ``desired_goal`` collapses to ~0, and every HER-relabelled goal is then normalised to the
        +-5 clip; ``("observation",)`` leaves the goals raw
    :param normalize: wrap the training env in :class:`~sb3_aacher.common.normalize.GoalVecNormalize` (rl-zoo3's
        Fetch configurations for TQC do not normalise)
    :param normalize_kwargs: its keywords (``None``: :data:`sb3_aacher.presets.BASELINES_NORMALIZE`)
    :param checkpoint_dir: where the run checkpoints itself between epochs and resumes from (one folder per
        seed in it, :meth:`checkpoint_path`); ``None``: no checkpoints
    :param checkpoint_interval: seconds of training between two checkpoints
    """

    setting: str
    algo: str
    env_id: str
    schedule: dict[str, int] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    her: bool = True
    n_envs: int = 1
    threshold: float | None = None
    final_test_episodes: int = 0
    action_noise: float | None = None
    norm_obs_keys: tuple[str, ...] | None = None
    normalize: bool = True
    normalize_kwargs: dict[str, Any] | None = None
    checkpoint_dir: str | None = None
    checkpoint_interval: float = 300.0

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo={self.algo!r} is not one of {', '.join(ALGORITHMS)}")

    @property
    def config_hash(self) -> str:
        """A short hash of everything but the setting's name: a changed schedule is a different run."""
        # Fields added later are hashed only away from their defaults, so that older results keep their keys.
        config = {
            k: v for k, v in self.record().items() if k != "setting" and not (k in _LATER_FIELDS and _LATER_FIELDS[k] == v)
        }
        return hashlib.sha1(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:10]

    def key(self, seed: int) -> str:
        """The resume key of this spec with ``seed``."""
        return f"{self.setting}|{self.env_id}|{self.config_hash}|{seed}"

    def record(self) -> dict[str, Any]:
        """The fields that define what the run computes, as the results JSONL keeps them."""
        return {k: v for k, v in asdict(self).items() if k not in _CHECKPOINT_FIELDS}

    def checkpoint_path(self, seed: int) -> Path | None:
        """The checkpoint folder of the run with ``seed`` (``None`` without a ``checkpoint_dir``)."""
        if self.checkpoint_dir is None:
            return None
        return Path(self.checkpoint_dir) / re.sub(r"[^A-Za-z0-9.+-]+", "_", self.key(seed))

    def normalizer(self) -> dict[str, Any] | None:
        """The ``GoalVecNormalize`` keywords of the run (``None``: not normalised)."""
        from sb3_aacher.presets import BASELINES_NORMALIZE

        if not self.normalize:
            return None
        keys = {"norm_obs_keys": list(self.norm_obs_keys)} if self.norm_obs_keys else {}
        return {**(self.normalize_kwargs or BASELINES_NORMALIZE), **keys}

    def model(self, env: Any, seed: int) -> Any:
        """The model of this spec on ``env``, seeded ``seed``."""
        from stable_baselines3 import A2C, DDPG, PPO
        from stable_baselines3.common.noise import NormalActionNoise

        from sb3_aacher import AACHER, FastHerReplayBuffer
        from sb3_aacher.presets import BaselinesDDPG

        classes: dict[str, type] = {"baselines_ddpg": BaselinesDDPG, "aacher": AACHER, "ddpg": DDPG, "ppo": PPO, "a2c": A2C}
        if self.algo == "tqc":
            from sb3_contrib import TQC  # the zoo extra

            classes["tqc"] = TQC
        kwargs = copy.deepcopy(self.hyperparams)  # SB3 edits the nested dicts it is given
        if self.algo in OFF_POLICY:
            kwargs["replay_buffer_class"] = FastHerReplayBuffer if self.her else None
            if not self.her:
                kwargs.pop("replay_buffer_kwargs", None)
        if self.action_noise is not None:
            n_actions = env.action_space.shape[0]
            kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), self.action_noise * np.ones(n_actions))
        return classes[self.algo]("MultiInputPolicy", env, seed=seed, device="cpu", **kwargs)

    def __call__(self, params: dict[str, Any], seed: int) -> tuple[float, dict[str, Any]]:
        """Train with ``seed``; fitness is the last test success rate, metrics the per-epoch curves."""
        from sb3_aacher.common.threads import set_torch_threads
        from sb3_aacher.epochs import EpochSchedule

        set_torch_threads()  # 1, or OMP_NUM_THREADS
        metrics = run_experiment(
            lambda env: self.model(env, seed),
            self.env_id,
            seed=seed,
            n_envs=self.n_envs,
            schedule=EpochSchedule(**self.schedule),
            normalize=self.normalizer(),
            threshold=self.threshold,
            final_test_episodes=self.final_test_episodes,
            checkpoint=self.checkpoint_path(seed),
            checkpoint_interval=self.checkpoint_interval,
        )
        return metrics["success"][-1], metrics


def zero_action_episodes(env: Any, n_episodes: int) -> tuple[float, float]:
    """Success rate and mean episode reward of the do-nothing policy (all-zero actions) over the next ``n_episodes``
    of the one-env VecEnv ``env``, which it resets first, as :func:`sb3_aacher.epochs.evaluate` does."""
    action = np.zeros((1, *env.action_space.shape), dtype=env.action_space.dtype)
    successes: list[float] = []
    rewards: list[float] = []
    total = 0.0
    env.reset()
    while len(successes) < n_episodes:
        _, reward, done, info = env.step(action)
        total += float(reward[0])
        if done[0]:
            successes.append(float(info[0].get("is_success", 0.0)))
            rewards.append(total)
            total = 0.0
    return float(np.mean(successes)), float(np.mean(rewards))


def zero_action_floor(env_id: str, n_episodes: int = 100, seed: int = TEST_SEED_OFFSET) -> dict[str, float]:
    """The do-nothing policy's success rate and mean episode reward on the first ``n_episodes`` of a test env of
    ``env_id`` seeded as the runs' test env of seed 0."""
    from stable_baselines3.common.env_util import make_vec_env

    register_envs()
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    try:
        success, reward = zero_action_episodes(env, n_episodes)
    finally:
        env.close()
    return {"episodes": n_episodes, "success": success, "reward": reward}


def final_test(model: Any, eval_env: Any, n_episodes: int) -> dict[str, Any]:
    """The final test of a run on ``n_episodes`` more episodes of its one-env ``eval_env``, and the do-nothing
    policy's success rate and reward on those very episodes (``floor_success``, ``floor_reward``).

    An episode's start and goal come from the env's random generator alone, so restoring the generator replays the
    same episodes; the pair then differs only by the policy, whatever the run's earlier tests (or a resume) drew.
    ``eval_env`` must have been reset since it was seeded (a fresh VecEnv seeds itself at its first reset), as
    :func:`sb3_aacher.epochs.train_epochs` leaves it.
    """
    from sb3_aacher.epochs import evaluate

    generators = copy.deepcopy(eval_env.get_attr("np_random"))
    success, reward, test_q = evaluate(model, eval_env, n_episodes)
    for index, generator in enumerate(generators):
        eval_env.set_attr("np_random", generator, indices=index)
    floor_success, floor_reward = zero_action_episodes(eval_env, n_episodes)
    return {
        "episodes": n_episodes,
        "success": success,
        "reward": reward,
        "test_q_mean": test_q,
        "floor_success": floor_success,
        "floor_reward": floor_reward,
    }


def resumed(record: dict[str, Any]) -> bool:
    """Whether the run of ``record`` resumed from a checkpoint: its process then ran for less time than its curve
    spans, which counts on from the saved epochs (the first save comes after minutes of training)."""
    return record["wall_time"] < record["metrics"]["wall_time"][-1]


def replayed_final_floor(record: dict[str, Any]) -> tuple[float, float]:
    """The do-nothing success rate and reward on the final test episodes of the uninterrupted run of ``record``.

    Its test env is rebuilt with the run's seed and stepped with zero actions through the same resets as the run's
    per-epoch tests, then through the final test's episodes: starts and goals come from the env's random generator
    alone, so these are the episodes the run was tested on. A run that resumed before its test env's generators
    were checkpointed drew other ones (:func:`resumed`).
    """
    from stable_baselines3.common.env_util import make_vec_env

    register_envs()
    env = make_vec_env(record["spec"]["env_id"], n_envs=1, seed=record["seed"] + TEST_SEED_OFFSET)
    try:
        for _ in range(record["metrics"]["epochs_run"]):
            zero_action_episodes(env, record["spec"]["schedule"]["n_test_episodes"])
        return zero_action_episodes(env, record["metrics"]["final"]["episodes"])
    finally:
        env.close()
