"""What the reproduction scripts share: the run target, the seed runner, the floor, the plots and the tables.

A run is one (setting, seed) pair: a :class:`RunSpec` (algorithm, env, epoch schedule, hyperparameters) called with
a seed builds the env and the model, trains epoch by epoch (:func:`sb3_aacher.epochs.train_epochs`) and returns the
per-epoch curves. :func:`run_all` submits every (setting, seed) pair that is not yet in the results JSONL to one
ga_tune executor at once, so the seeds run in parallel (2 processes here, a Dask cluster for the full protocol),
and appends each finished run to the JSONL as it arrives: a rerun skips the finished pairs. A run checkpoints
itself between epochs (every 5 minutes, under ``<results folder>/checkpoints/``), so a killed run resumes after its
last saved epoch; the checkpoint is deleted once the run's line is in the JSONL.

The scripts live outside the installed packages; they import this module as ``common`` with their own folder on
``sys.path`` (an installed dependency already owns the name ``benchmarks``). Dask workers of a cluster need the
same: start them with ``PYTHONPATH=<repo>/benchmarks/reproduce``.
"""

from __future__ import annotations

import argparse
import ast
import copy
import hashlib
import json
import math
import re
import shutil
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
ZOO_CONFIGS = ROOT / "zoo_configs"

# The machine line and the page writer are shared with the other benchmarks, one folder up.
sys.path.insert(0, str(ROOT / "benchmarks"))
from _machine import machine_description  # noqa: E402
from _page import write_page  # noqa: E402, F401 (the scripts import it from here)

#: every env a reproduction script knows (Fetch via gymnasium-robotics, the rest via ``import aubo_envs``)
KNOWN_ENVS = (
    "FetchReach-v4",
    "FetchPush-v4",
    "FetchPickAndPlace-v4",
    "FetchSlide-v4",
    "AuboReach-v0",
    "AuboReachFixed-v0",
    "DoorOpening-v0",
)

#: algorithm names a :class:`RunSpec` accepts
ALGORITHMS = ("baselines_ddpg", "aacher", "ddpg", "tqc", "ppo", "a2c")

#: what the executor's forkserver imports once
PRELOAD = (
    "torch",
    "stable_baselines3",
    "gymnasium",
    "gymnasium_robotics",
    "sb3_aacher.epochs",
    "sb3_aacher.presets",
    "common",
)

#: a run with seed ``s`` tests on an env seeded ``s + TEST_SEED_OFFSET``
TEST_SEED_OFFSET = 10_000

# rl-zoo3 keys that describe the schedule or the env, not the model: the RunSpec's schedule replaces them
_SCHEDULE_KEYS = {"n_timesteps", "policy", "n_envs", "train_freq", "gradient_steps", "normalize", "replay_buffer_class"}

# RunSpec fields that say where and how often a run checkpoints, not what it computes: not part of its key
_CHECKPOINT_FIELDS = ("checkpoint_dir", "checkpoint_interval")

# RunSpec fields added after results were recorded, with the default that the older runs had: hashed only away from it
_LATER_FIELDS = {"normalize": True, "normalize_kwargs": None}

#: ``--schedule`` choices: the authors' (one Polyak update per cycle, simultaneous gradients, Xavier-uniform weights,
#: baselines' normaliser: the zoo configs' keys) or SB3's per-gradient-step schedule that the earlier rows ran
SCHEDULES = ("authors", "per-step")

# the zoo-config keys of the authors' schedule, dropped for ``--schedule per-step``
_AUTHORS_KEYS = ("target_update_interval", "simultaneous_gradients")


class UsageError(Exception):
    """Bad command-line input: the scripts print it and exit with status 2."""


def parse_zoo_value(value: Any) -> Any:
    """An rl-zoo3 value with its ``"dict(key=literal, ...)"`` strings turned into dicts, without ``eval``.

    ``"dict(net_arch=[256, 256], layer_norm=False)"`` -> ``{"net_arch": [256, 256], "layer_norm": False}``; anything
    else is returned as it is. Only keyword arguments that are Python literals are accepted.
    """
    if not (isinstance(value, str) and value.startswith("dict(")):
        return value
    call = ast.parse(value, mode="eval").body
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "dict" and not call.args):
        raise ValueError(f"not a dict(...) of keywords: {value!r}")
    return {keyword.arg: ast.literal_eval(keyword.value) for keyword in call.keywords}


def zoo_hyperparams(config_file: str, env_id: str) -> dict[str, Any]:
    """The model keywords of ``zoo_configs/<config_file>`` for ``env_id`` (schedule keys dropped, strings parsed)."""
    with open(ZOO_CONFIGS / config_file) as f:
        configs = yaml.safe_load(f)
    if env_id not in configs:
        raise UsageError(f"{config_file} has no entry for {env_id}; it has {', '.join(configs)}")
    return {key: parse_zoo_value(value) for key, value in configs[env_id].items() if key not in _SCHEDULE_KEYS}


def zoo_model_and_normalize(
    config_file: str, env_id: str, schedule: str, n_batches: int
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The model keywords of ``zoo_configs/<config_file>`` for ``env_id`` under the ``schedule`` (of
    :data:`SCHEDULES`) with ``n_batches`` gradient steps per cycle, and the ``GoalVecNormalize`` keywords (``None``:
    :data:`sb3_aacher.presets.BASELINES_NORMALIZE`, what the per-step rows ran with).

    ``authors``: the targets are updated once per cycle (``target_update_interval = n_batches``), with the config's
    other authors' options; ``per-step``: those keys are dropped, so the keywords are exactly the earlier rows'.
    """
    if schedule not in SCHEDULES:
        raise UsageError(f"--schedule {schedule!r}: choose from {', '.join(SCHEDULES)}")
    hyperparams = zoo_hyperparams(config_file, env_id)
    if schedule == "per-step":
        for key in _AUTHORS_KEYS:
            hyperparams.pop(key, None)
        hyperparams["policy_kwargs"] = {k: v for k, v in hyperparams.get("policy_kwargs", {}).items() if k != "weight_init"}
        return hyperparams, None
    hyperparams["target_update_interval"] = max(n_batches, 1)
    with open(ZOO_CONFIGS / config_file) as f:
        normalize = parse_zoo_value(yaml.safe_load(f)[env_id]["normalize"])
    return hyperparams, normalize


def schedule_label(record: dict[str, Any]) -> str:
    """``"authors'"`` for a run with the authors' schedule (simultaneous gradients), ``"per-step"`` for SB3's."""
    return "authors'" if record["spec"]["hyperparams"].get("simultaneous_gradients") else "per-step"


def zoo_gradient_steps(config_file: str, env_id: str) -> int:
    """The ``gradient_steps`` (gradient steps per cycle) of ``zoo_configs/<config_file>`` for ``env_id``."""
    with open(ZOO_CONFIGS / config_file) as f:
        return int(yaml.safe_load(f)[env_id]["gradient_steps"])


def import_envs() -> None:
    """Register the Fetch envs (gymnasium-robotics) and the Aubo envs."""
    import gymnasium as gym
    import gymnasium_robotics

    import aubo_envs  # noqa: F401  (registers AuboReach-v0, AuboReachFixed-v0, DoorOpening-v0...)

    gym.register_envs(gymnasium_robotics)


@dataclass(frozen=True)
class RunSpec:
    """One setting on one env; ``spec(params, seed)`` trains it with ``seed`` (a ga_tune target, picklable).

    :param setting: the name in the tables, e.g. ``"DDPG+HER"`` or ``"A10C10"``
    :param algo: one of :data:`ALGORITHMS`: ``baselines_ddpg`` (:class:`sb3_aacher.presets.BaselinesDDPG`),
        ``aacher`` (:class:`sb3_aacher.AACHER`), SB3's ``ddpg``, ``ppo``, ``a2c``, or sb3-contrib's ``tqc``
    :param env_id: gymnasium id
    :param schedule: keywords of :class:`sb3_aacher.epochs.EpochSchedule`
    :param hyperparams: model keywords (``replay_buffer_class`` is set from ``her``)
    :param her: relabel with ``HerReplayBuffer`` (off-policy algorithms only)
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

    def _model(self, env: Any, seed: int) -> Any:
        from stable_baselines3 import A2C, DDPG, PPO
        from stable_baselines3.common.noise import NormalActionNoise

        from sb3_aacher import AACHER, FastHerReplayBuffer
        from sb3_aacher.presets import BaselinesDDPG

        classes = {"baselines_ddpg": BaselinesDDPG, "aacher": AACHER, "ddpg": DDPG, "ppo": PPO, "a2c": A2C}
        if self.algo == "tqc":
            from sb3_contrib import TQC  # the zoo extra

            classes["tqc"] = TQC
        kwargs = copy.deepcopy(self.hyperparams)  # SB3 edits the nested dicts it is given
        if self.algo in ("baselines_ddpg", "aacher", "ddpg", "tqc"):
            # batches equal to SB3's HerReplayBuffer's under the same seed, faster (docs/results/her_sampling.md)
            kwargs["replay_buffer_class"] = FastHerReplayBuffer if self.her else None
            if not self.her:
                kwargs.pop("replay_buffer_kwargs", None)
        if self.action_noise is not None:
            n_actions = env.action_space.shape[0]
            kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), self.action_noise * np.ones(n_actions))
        return classes[self.algo]("MultiInputPolicy", env, seed=seed, device="cpu", **kwargs)

    def __call__(self, params: dict[str, Any], seed: int) -> tuple[float, dict[str, Any]]:
        """Train with ``seed``; fitness is the last test success rate, metrics the per-epoch curves."""
        from stable_baselines3.common.env_util import make_vec_env

        from sb3_aacher.common.normalize import GoalVecNormalize
        from sb3_aacher.common.threads import set_torch_threads
        from sb3_aacher.epochs import EpochSchedule, first_epoch_reaching, history_curves, train_epochs
        from sb3_aacher.presets import BASELINES_NORMALIZE

        set_torch_threads()  # 1, or OMP_NUM_THREADS
        import_envs()
        keys = {"norm_obs_keys": list(self.norm_obs_keys)} if self.norm_obs_keys else {}
        env = make_vec_env(self.env_id, n_envs=self.n_envs, seed=seed)
        if self.normalize:
            env = GoalVecNormalize(env, **(self.normalize_kwargs or BASELINES_NORMALIZE), **keys)
        eval_env = make_vec_env(self.env_id, n_envs=1, seed=seed + TEST_SEED_OFFSET)
        try:
            model = self._model(env, seed)
            schedule = EpochSchedule(**self.schedule)
            threshold = self.threshold

            def reached(history: list) -> bool:
                return threshold is not None and history[-1].success_rate >= threshold

            history = train_epochs(
                model,
                eval_env,
                schedule,
                stop=reached,
                checkpoint=self.checkpoint_path(seed),
                checkpoint_interval=self.checkpoint_interval,
            )
            curves = history_curves(history)
            success = curves["success"]
            metrics: dict[str, Any] = {
                "epochs_run": len(history),
                "epochs_to_target": first_epoch_reaching(success, threshold) if threshold is not None else None,
                **curves,
            }
            if self.final_test_episodes:
                metrics["final"] = final_test(model, eval_env, self.final_test_episodes)
            return success[-1], metrics
        finally:
            env.close()
            eval_env.close()


def load_records(path: Path) -> list[dict[str, Any]]:
    """The finished runs of a results JSONL (a torn last line, from a kill mid-write, is ignored)."""
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def run_all(
    specs: Sequence[RunSpec],
    seeds: Sequence[int],
    results: Path,
    *,
    executor: str = "process",
    workers: int = 2,
    dask_address: str | None = None,
    timeout: float | None = None,
) -> list[dict[str, Any]]:
    """Run every (spec, seed) pair not yet finished in ``results``; return the records of all finished pairs.

    All missing pairs are submitted to one executor at once, so seeds and settings run in parallel on its workers.
    Each finished run is appended to ``results`` (JSONL) as soon as it arrives; a failed run is recorded with its
    error and retried by the next call. Every run checkpoints under ``<results folder>/checkpoints/`` (a spec's own
    ``checkpoint_dir`` wins), so a run killed with this call resumes with the next; a finished run's checkpoint is
    deleted once its line is written.
    """
    from tqdm import tqdm

    from ga_tune.executors import EvalTask, make_executor

    results.parent.mkdir(parents=True, exist_ok=True)
    checkpoints = str(results.parent / "checkpoints")
    specs = [spec if spec.checkpoint_dir else replace(spec, checkpoint_dir=checkpoints) for spec in specs]
    wanted = {spec.key(seed): (spec, seed) for spec in specs for seed in seeds}
    done = {r["key"]: r for r in load_records(results) if r["status"] == "ok" and r["key"] in wanted}
    todo = [(key, *pair) for key, pair in wanted.items() if key not in done]
    tasks = [EvalTask(i, spec, {}, (seed,)) for i, (_, spec, seed) in enumerate(todo)]
    if tasks:
        pool = make_executor(executor, workers=workers, timeout=timeout, address=dask_address, preload=PRELOAD)
        try:
            with open(results, "a") as f, tqdm(total=len(wanted), initial=len(done), desc="runs", unit="run") as bar:
                for result in pool.run(tasks):
                    key, spec, seed = todo[result.eval_id]
                    record = {
                        "key": key,
                        "setting": spec.setting,
                        "env": spec.env_id,
                        "seed": seed,
                        "n_envs": spec.n_envs,
                        "spec": spec.record(),
                        "status": result.status,
                        "error": result.error,
                        "wall_time": result.wall_time,
                        "worker": result.worker,
                        "metrics": result.metrics[0] if result.metrics else None,
                    }
                    f.write(json.dumps(record, default=str) + "\n")
                    f.flush()
                    if result.status == "ok":
                        done[key] = record
                        shutil.rmtree(spec.checkpoint_path(seed), ignore_errors=True)
                    else:
                        tqdm.write(f"{spec.setting} on {spec.env_id}, seed {seed}: {result.status}: {result.error}")
                    bar.update()
        finally:
            pool.close()
    return [done[key] for key in wanted if key in done]


def zero_action_episodes(env: Any, n_episodes: int) -> tuple[float, float]:
    """Success rate and mean episode reward of the do-nothing policy (all-zero actions) over the next ``n_episodes``
    of the one-env VecEnv ``env``, which it resets first, as :func:`sb3_aacher.epochs.evaluate` does."""
    action = np.zeros((1, *env.action_space.shape), dtype=env.action_space.dtype)
    successes, rewards, total = [], [], 0.0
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

    import_envs()
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    success, reward = zero_action_episodes(env, n_episodes)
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

    import_envs()
    env = make_vec_env(record["spec"]["env_id"], n_envs=1, seed=record["seed"] + TEST_SEED_OFFSET)
    for _ in range(record["metrics"]["epochs_run"]):
        zero_action_episodes(env, record["spec"]["schedule"]["n_test_episodes"])
    floor = zero_action_episodes(env, record["metrics"]["final"]["episodes"])
    env.close()
    return floor


def floors(env_ids: Iterable[str], cache: Path, n_episodes: int = 100) -> dict[str, dict[str, float]]:
    """The zero-action floor of each env, measured once and kept in the JSON file ``cache`` (all envs measured so far)."""
    known = json.loads(cache.read_text()) if cache.exists() else {}
    for env_id in env_ids:
        if known.get(env_id, {}).get("episodes", 0) < n_episodes:
            known[env_id] = zero_action_floor(env_id, n_episodes)
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(known, indent=1))
    return known


def curves(records: Iterable[dict[str, Any]], metric: str = "success") -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch env steps and a (runs x epochs) array of ``metric``; a run that stopped early holds its last value.

    The env-step axis is that of the longest run (every run of one spec has the same schedule).
    """
    runs = [r["metrics"] for r in records]
    longest = max(runs, key=lambda m: len(m[metric]))
    steps = np.asarray(longest["env_steps"], dtype=float)
    values = np.array([m[metric] + [m[metric][-1]] * (len(steps) - len(m[metric])) for m in runs], dtype=float)
    return steps, values


def plot_curves(
    groups: dict[str, list[dict[str, Any]]],
    path: Path,
    *,
    title: str,
    metric: str = "success",
    floor: float | None = None,
    hold_note: bool = False,
) -> None:
    """Mean test ``metric`` (``success`` or ``reward``) against env steps (all workers) per setting, with the min-max
    band over seeds.

    :param groups: setting name -> its finished records on one env
    :param floor: the do-nothing value of ``metric``, drawn as a dashed line
    :param hold_note: say in the title that runs stop at the target and hold their last value
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for setting, records in groups.items():
        if not records:
            continue
        steps, values = curves(records, metric)
        seeds = f"{len(records)} seed{'s' if len(records) > 1 else ''}"
        line = ax.plot(steps, values.mean(axis=0), label=f"{setting} ({seeds})")[0]
        ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color=line.get_color(), alpha=0.2)
    if floor is not None:
        ax.axhline(floor, color="grey", linestyle="--", linewidth=1, label="zero-action floor")
    ax.set_xlabel("env steps (all workers)")
    # "400k", not "400000": six-digit tick labels run into each other
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    if metric == "success":
        ax.set_ylabel("test success rate")
        ax.set_ylim(-0.02, 1.02)
    else:
        ax.set_ylabel(f"test episode {metric}")
    ax.set_title(title + ("\n(runs stop at the target and hold their last value)" if hold_note else ""), fontsize=10)
    # Below the axes: inside, any corner covers some setting's late curve.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def mean_range(values: Sequence[float], digits: int = 0) -> str:
    """``mean [min, max]`` of ``values`` (``-`` when empty)."""
    if not values:
        return "-"
    fmt = f"{{:,.{digits}f}}"
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(float(np.mean(values)))} [{fmt.format(min(values))}, {fmt.format(max(values))}]"


def machine_line() -> str:
    """The machine, from ``benchmarks/_machine.py``, plus the load average at the time of writing."""
    load = ", ".join(f"{x:.2f}" for x in _load_average())
    return f"{machine_description()}; load average when the page was written {load}"


def _load_average() -> tuple[float, ...]:
    try:
        with open("/proc/loadavg") as f:
            return tuple(float(x) for x in f.read().split()[:3])
    except OSError:
        return (math.nan,)


def add_common_arguments(parser: argparse.ArgumentParser, *, default_envs: str, default_epochs: int, out: str) -> None:
    """The flags every reproduction script has."""
    parser.add_argument("--seeds", default="0-9", help="seeds: a range '0-9', a list '0,3,5' or one seed '4' (default 0-9)")
    parser.add_argument("--epochs", type=int, default=default_epochs, help=f"epochs per run (default {default_epochs})")
    parser.add_argument("--workers", type=int, default=2, help="concurrent runs of the process/dask executor (default 2)")
    parser.add_argument("--executor", default="process", choices=("serial", "process", "dask"), help="(default process)")
    parser.add_argument("--dask-address", default=None, help="Dask scheduler, tcp://host:8786 (default: a local cluster)")
    parser.add_argument("--envs", default=default_envs, help=f"comma-separated env ids (default {default_envs})")
    parser.add_argument("--out", default=out, help=f"results folder: JSONL, markdown, PNG (default {out})")
    parser.add_argument("--report-only", action="store_true", help="run nothing; rewrite the page from the JSONL")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per run before it is killed (default none)")
    parser.add_argument(
        "--schedule",
        default="authors",
        choices=SCHEDULES,
        help="authors: one target update per cycle, simultaneous gradients, Xavier init, baselines' normaliser (the zoo "
        "configs); per-step: SB3's target update after every gradient step, as the earlier rows (default authors)",
    )


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,5"`` or one seed ``"4"`` -> a list of distinct non-negative seeds."""
    try:
        if "-" in text:
            low, high = (int(part) for part in text.split("-"))
            seeds = list(range(low, high + 1))
        else:
            seeds = [int(part) for part in text.split(",")]
    except ValueError:
        raise UsageError(f"--seeds {text!r}: use a range '0-9', a list '0,3,5' or one seed '4'") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds {text!r}: need at least one seed, all distinct and >= 0")
    return seeds


def parse_envs(text: str) -> list[str]:
    """Comma-separated env ids, each one of :data:`KNOWN_ENVS`."""
    envs = [env.strip() for env in text.split(",") if env.strip()]
    unknown = [env for env in envs if env not in KNOWN_ENVS]
    if unknown or not envs:
        raise UsageError(f"--envs: unknown env {', '.join(unknown) or text!r}; choose from {', '.join(KNOWN_ENVS)}")
    return envs


def check_positive(**values: int) -> None:
    """A :class:`UsageError` for the first value below 1."""
    for name, value in values.items():
        if value < 1:
            raise UsageError(f"--{name.replace('_', '-')} {value}: must be >= 1")


def main_guard(main: Any, argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)``; a :class:`UsageError` becomes one line on stderr and exit status 2."""
    try:
        main(argv)
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def latest_groups(records: Iterable[dict[str, Any]], *fields: str) -> dict[tuple, list[dict[str, Any]]]:
    """Finished records grouped by ``fields`` (e.g. setting, env); a group run under several configurations (another
    ``--epochs``...) keeps only the configuration of its most recent record, so that none is mixed with another."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for record in records:
        if record["status"] == "ok":
            groups.setdefault(tuple(record[f] for f in fields), []).append(record)
    latest = {}
    for group, members in groups.items():
        config = members[-1]["key"].rsplit("|", 2)[1]
        by_seed = {r["seed"]: r for r in members if r["key"].rsplit("|", 2)[1] == config}
        latest[group] = [by_seed[seed] for seed in sorted(by_seed)]
    return latest
