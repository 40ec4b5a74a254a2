"""Checkpoints of an epoch-by-epoch training run, so that a killed run resumes after its last saved epoch.

A checkpoint is a folder holding the model's weights and optimiser states, the learned tensors that SB3 keeps
outside them (SAC's and TQC's entropy coefficient), its replay buffer (the filled part only: SB3 allocates the whole
capacity up front, 0.5 GB for FetchPush's 10^6 transitions), its ``VecNormalize`` statistics, and the run's epoch
records. A save writes each file under a new name, and then replaces ``state.json``, which names them, in one atomic
rename; the previous files are deleted only after that. A kill at any moment therefore leaves either the previous
checkpoint or the new one, never a mix.

Resuming loads all of that into the caller's freshly built model, so training goes on with the same weights, data
and counters. Given the run's test env, a checkpoint also keeps its random generators, from which every test episode's
start and goal are drawn: a resumed run tests on the very episodes an uninterrupted one would have. The training envs
start new episodes and their random streams are not restored, so the continuation is not bit-identical to an
uninterrupted run.
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.vec_env import VecEnv

STATE_FILE = "state.json"

# The files a save writes (and their temporaries): the only ones it ever deletes, whatever else the folder holds.
_SAVED_FILE = re.compile(r"(parameters|variables|replay_buffer|normalize)-\d+\.(pt|pkl)(\.tmp)?")

# The model's counters that ``set_parameters`` does not restore.
_COUNTERS = ("num_timesteps", "_episode_num", "_n_updates")


def _replace_atomically(path: Path, write: Any) -> None:
    """Write ``path`` through ``write(file)`` into a temporary file, flush it to disk and rename it into place."""
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, path)


def _per_transition(buffer: ReplayBuffer) -> list[str]:
    """The buffer's attributes that hold one row per transition: arrays, or dicts of arrays, of ``buffer_size`` rows."""

    def rows(value: Any) -> bool:
        return isinstance(value, np.ndarray) and value.shape[:1] == (buffer.buffer_size,)

    return [
        name
        for name, value in vars(buffer).items()
        if rows(value) or (isinstance(value, dict) and value and all(map(rows, value.values())))
    ]


def _trimmed(buffer: ReplayBuffer) -> tuple[ReplayBuffer, list[str]]:
    """A shallow copy of ``buffer`` with its per-transition arrays cut to the filled rows, and their names."""
    if buffer.full:
        return buffer, []
    names = _per_transition(buffer)
    trimmed = copy.copy(buffer)  # HerReplayBuffer's copy drops its env, as its pickle does
    for name in names:
        value = getattr(buffer, name)
        cut = {k: v[: buffer.pos] for k, v in value.items()} if isinstance(value, dict) else value[: buffer.pos]
        setattr(trimmed, name, cut)
    return trimmed, names


def _padded(buffer: ReplayBuffer, names: list[str]) -> ReplayBuffer:
    """``buffer`` with the arrays ``names`` grown back to ``buffer_size`` rows (zeros after the filled ones)."""

    def grow(value: np.ndarray) -> np.ndarray:
        full = np.zeros((buffer.buffer_size, *value.shape[1:]), dtype=value.dtype)
        full[: len(value)] = value
        return full

    for name in names:
        value = getattr(buffer, name)
        setattr(buffer, name, {k: grow(v) for k, v in value.items()} if isinstance(value, dict) else grow(value))
    return buffer


def save_checkpoint(
    folder: str | Path, model: BaseAlgorithm, records: list[dict], schedule: dict, test_env: VecEnv | None = None
) -> None:
    """Save ``model`` after ``len(records)`` epochs of ``schedule`` into ``folder`` (created if needed).

    :param folder: the checkpoint folder of this run
    :param model: the model being trained, with its env
    :param records: the epoch records so far, as JSON-ready dicts
    :param schedule: the run's epoch schedule, as a dict: a resume under another schedule is refused
    :param test_env: the run's test env, whose random generators are saved too (``None``: they are not)
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tag = len(records)
    files = {"parameters": f"parameters-{tag}.pt"}
    _replace_atomically(folder / files["parameters"], lambda f: th.save(model.get_parameters(), f))
    # get_parameters holds only state dicts; SB3 saves tensors such as SAC's log_ent_coef beside them
    _, variable_names = model._get_torch_save_params()
    if variable_names:
        files["variables"] = f"variables-{tag}.pt"
        variables = {name: recursive_getattr(model, name) for name in variable_names}
        _replace_atomically(folder / files["variables"], lambda f: th.save(variables, f))
    if isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None:
        files["replay_buffer"] = f"replay_buffer-{tag}.pkl"
        payload = _trimmed(model.replay_buffer)
        _replace_atomically(folder / files["replay_buffer"], lambda f: pickle.dump(payload, f, protocol=5))
    normalize = model.get_vec_normalize_env()
    if normalize is not None:
        files["normalize"] = f"normalize-{tag}.pkl"
        statistics = {"obs_rms": normalize.obs_rms, "ret_rms": normalize.ret_rms}
        _replace_atomically(folder / files["normalize"], lambda f: pickle.dump(statistics, f))
    state = {
        "schedule": schedule,
        "records": records,
        "counters": {name: int(getattr(model, name)) for name in _COUNTERS},
        "files": files,
    }
    if test_env is not None:
        state["test_env_random"] = [generator.bit_generator.state for generator in test_env.get_attr("np_random")]
    _replace_atomically(folder / STATE_FILE, lambda f: f.write(json.dumps(state, indent=1).encode()))
    for path in folder.iterdir():
        if _SAVED_FILE.fullmatch(path.name) and path.name not in files.values():
            path.unlink()


def load_checkpoint(folder: str | Path, model: BaseAlgorithm, schedule: dict, test_env: VecEnv | None = None) -> list[dict]:
    """Load the checkpoint in ``folder`` into ``model`` and :return: its epoch records (``[]`` if there is none).

    :param folder: the checkpoint folder of this run
    :param model: a freshly built model of the same configuration, with its env
    :param schedule: the epoch schedule of the run to resume, as a dict; it must be the checkpoint's
    :param test_env: the run's test env, freshly built: it gets the saved random generators back (when the
        checkpoint has them), so that its next test episodes are those the saved run would have drawn
    :raises ValueError: if the checkpoint is unreadable, or was saved under another schedule
    """
    folder = Path(folder)
    state_path = folder / STATE_FILE
    if not state_path.exists():
        return []
    try:
        state = json.loads(state_path.read_text())
        files = state["files"]
        if state["schedule"] != schedule:
            raise ValueError(f"it was saved under the schedule {state['schedule']}, not {schedule}")
        model.set_parameters(th.load(folder / files["parameters"], weights_only=True), exact_match=True)
        if "variables" in files:
            for name, value in th.load(folder / files["variables"], weights_only=True).items():
                recursive_getattr(model, name).data.copy_(value.data)  # in place: the optimiser keeps its tensor
        if "replay_buffer" in files:
            with open(folder / files["replay_buffer"], "rb") as f:
                payload = pickle.load(f)
            # A buffer pickled whole (SB3's save_replay_buffer) loads as well.
            buffer = payload if isinstance(payload, ReplayBuffer) else _padded(*payload)
            if buffer.buffer_size != model.replay_buffer.buffer_size:
                raise ValueError(f"its replay buffer holds {buffer.buffer_size} transitions, the model's {model.buffer_size}")
            if isinstance(buffer, HerReplayBuffer):
                buffer.set_env(model.get_env())
            buffer.device = model.device
            model.replay_buffer = buffer
        normalize = model.get_vec_normalize_env()
        if ("normalize" in files) != (normalize is not None):
            raise ValueError("its env normalisation does not match the model's env")
        if normalize is not None:
            with open(folder / files["normalize"], "rb") as f:
                statistics = pickle.load(f)
            normalize.obs_rms, normalize.ret_rms = statistics["obs_rms"], statistics["ret_rms"]
        for name, value in state["counters"].items():
            setattr(model, name, value)
        if test_env is not None:
            test_env.reset()  # a fresh VecEnv applies its seed at its first reset, which would replace restored generators
            if "test_env_random" in state:
                _restore_generators(test_env, state["test_env_random"])
        return list(state["records"])
    except (OSError, KeyError, TypeError, ValueError, RuntimeError, pickle.UnpicklingError, EOFError) as error:
        raise ValueError(
            f"cannot resume from the checkpoint {folder}: {error}. Delete that folder to start the run afresh."
        ) from error


def _restore_generators(env: VecEnv, states: list[dict]) -> None:
    """Give each of ``env``'s envs the random generator whose bit-generator state is in ``states``."""
    if len(states) != env.num_envs:
        raise ValueError(f"it saved the random state of {len(states)} test envs, the run has {env.num_envs}")
    for index, state in enumerate(states):
        generator = np.random.Generator(getattr(np.random, state["bit_generator"])())
        generator.bit_generator.state = state
        env.set_attr("np_random", generator, indices=index)
