"""
``aubo-run-policy``: run a trained AACHER/DDPG/TD3/SAC policy deterministically on an Aubo env, in simulation or on the
robot over ROS 1.

.. code-block:: bash

    aubo-run-policy --model runs/reach/model.zip --env AuboReachFixed-v0 --backend sim --episodes 3
    aubo-run-policy --model runs/reach/model.zip --env AuboReachFixed-v0 --backend ros --speed-scale 0.1

On ``ros`` the env drives :class:`aubo_envs.ros.RosJointBackend` (``joint_path_command`` out, ``joint_states`` in;
``aubo-sim-node`` serves the simulated arm there) and asks for confirmation before the first motion (``--yes`` skips
it). Ctrl-C sends a stop command and closes the connection. Each episode prints one line: success, final error,
return.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import pickle
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

#: The algorithms ``--algo`` names; ``auto`` reads the policy's module from the saved model.
ALGOS = ("auto", "aacher", "ddpg", "td3", "sac")


class _Failure(Exception):
    """A problem to report in one line; ``status`` is the exit status."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="aubo-run-policy", description=__doc__.split("\n\n")[0].strip())
    parser.add_argument("--model", required=True, help="the saved model (.zip) of AACHER, DDPG, TD3 or SAC")
    parser.add_argument("--vecnormalize", default=None, help="VecNormalize statistics (.pkl) saved with the model, if any")
    parser.add_argument("--algo", choices=ALGOS, default="auto", help="the model's algorithm (default: from the file)")
    parser.add_argument("--env", default="AuboReachFixed-v0", help="Aubo env id (default AuboReachFixed-v0)")
    parser.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="env constructor arguments, as for gym.make, e.g. goal=fixed action_mode=delta",
    )
    parser.add_argument("--backend", choices=("sim", "ros"), default="sim", help="sim: MuJoCo here; ros: the robot")
    parser.add_argument("--episodes", type=int, default=1, help="episodes to run (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode's reset (default 0)")
    parser.add_argument(
        "--speed-scale", type=float, default=0.1, help="ros: share of the Aubo i5's velocity limits, in (0, 1] (default 0.1)"
    )
    parser.add_argument("--command-topic", default="joint_path_command", help="ros: default joint_path_command")
    parser.add_argument("--state-topic", default="joint_states", help="ros: default joint_states")
    parser.add_argument("--timeout", type=float, default=2.0, help="ros: seconds to wait for joint states (default 2)")
    parser.add_argument("--yes", action="store_true", help="ros: start moving without asking")
    parser.add_argument("--num-threads", type=int, default=None, help="torch threads (default OMP_NUM_THREADS, else 1)")
    return parser


def _env_kwargs(pairs: list[str], parser: argparse.ArgumentParser) -> dict[str, Any]:
    kwargs: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.isidentifier():
            parser.error(f"--env-kwargs {pair} must be KEY=VALUE, e.g. goal=fixed")
        try:
            kwargs[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            kwargs[key] = value  # a bare word is a string
    if "backend" in kwargs:
        parser.error("--env-kwargs cannot set backend; use --backend")
    return kwargs


def _algorithm(model: Path, algo: str) -> Any:
    from stable_baselines3 import SAC, TD3

    from sb3_aacher import AACHER

    if algo == "auto":
        try:
            module = json.loads(zipfile.ZipFile(model).read("data"))["policy_class"]["__module__"]
        except (zipfile.BadZipFile, KeyError, TypeError, ValueError) as error:
            raise _Failure(
                f"--model {model} is not a Stable-Baselines3 model ({error}); pass the .zip save() wrote", 2
            ) from None
        # e.g. sb3_aacher.aacher.policies, stable_baselines3.td3.policies (DDPG's too), stable_baselines3.sac.policies
        algo = "aacher" if module.startswith("sb3_aacher") else module.split(".")[1 if "." in module else 0]
    # DDPG is TD3 with other defaults: the saved policy is a TD3 policy either way.
    classes = {"aacher": AACHER, "ddpg": TD3, "td3": TD3, "sac": SAC}
    if algo not in classes:
        raise _Failure(f"--model {model} holds a {algo} policy; pass --algo with one of {list(classes)}", 2)
    return classes[algo]


def _check_spaces(what: str, expected: Any, actual: Any, env_id: str) -> None:
    if expected != actual:
        raise _Failure(
            f"the {what} was trained with {expected}, but {env_id} has {actual}: pass the --env it was trained on", 2
        )


def _confirm(env_id: str, args: argparse.Namespace, backend: Any) -> bool:
    positions = ", ".join(f"{value:.3f}" for value in backend.read().positions)
    print(
        f"About to move the robot on {backend.command_topic}: {args.episodes} episode(s) of {env_id} at "
        f"{args.speed_scale:g} x the Aubo i5's velocity limits, from joints [{positions}] rad; each episode starts "
        "by moving to the task's start pose. Keep the emergency stop at hand; Ctrl-C stops the arm.",
        flush=True,
    )
    try:
        return input("Type yes to start: ").strip().lower() == "yes"
    except EOFError:
        return False


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    model_path = Path(args.model)
    if not model_path.is_file():
        parser.error(f"--model {model_path} is not a file; pass the .zip that the model's save() wrote")
    if args.vecnormalize is not None and not Path(args.vecnormalize).is_file():
        parser.error(f"--vecnormalize {args.vecnormalize} is not a file; pass the .pkl saved with the model, or leave it out")

    os.environ.setdefault("MUJOCO_GL", "osmesa")
    import gymnasium as gym
    import numpy as np

    import aubo_envs
    from aubo_envs.reach import AuboReachEnv
    from sb3_aacher.common.threads import set_torch_threads

    if args.env not in aubo_envs.ENV_IDS:
        parser.error(f"--env {args.env} is not an Aubo env; pass one of {list(aubo_envs.ENV_IDS)}")
    if args.backend == "ros" and not args.env.startswith("AuboReach"):
        parser.error(f"--env {args.env} runs only in simulation (the door's angle comes from MuJoCo); use --backend sim")
    env_kwargs = _env_kwargs(args.env_kwargs, parser)
    set_torch_threads(args.num_threads)
    algorithm = _algorithm(model_path, args.algo)
    try:
        # Only predict() runs here: a one-slot plain buffer replaces the saved one (HER's would need the env to load).
        replay: dict[str, Any] = {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1}
        model = algorithm.load(model_path, device="cpu", custom_objects=replay)
    except Exception as error:  # a model of another algorithm or a broken file: say which and how to fix it
        raise _Failure(f"cannot load --model {model_path} as {algorithm.__name__}: {error}; pass --algo", 2) from None
    normalizer = None
    if args.vecnormalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        with open(args.vecnormalize, "rb") as file:
            normalizer = pickle.load(file)
        if not isinstance(normalizer, VecNormalize):
            raise _Failure(f"--vecnormalize {args.vecnormalize} holds a {type(normalizer).__name__}, not VecNormalize", 2)
        normalizer.training, normalizer.norm_reward = False, False

    backend = None
    if args.backend == "ros":
        from aubo_envs.ros import RosJointBackend

        backend = RosJointBackend(
            command_topic=args.command_topic,
            state_topic=args.state_topic,
            speed_scale=args.speed_scale,
            timeout=args.timeout,
        )
    try:
        if backend is not None:
            env_kwargs["backend"] = backend
        env = gym.make(args.env, **env_kwargs)
    except (TypeError, ValueError) as error:
        if backend is not None:
            backend.close()
        raise _Failure(f"--env {args.env} with --env-kwargs {' '.join(args.env_kwargs)}: {error}", 2) from None
    interrupted = False
    try:
        _check_spaces("model", model.observation_space, env.observation_space, args.env)
        _check_spaces("model", model.action_space, env.action_space, args.env)
        if normalizer is not None:
            _check_spaces("--vecnormalize statistics", normalizer.observation_space, env.observation_space, args.env)
        if backend is not None and not args.yes and not _confirm(args.env, args, backend):
            print("aborted: nothing was moved", file=sys.stderr)
            return 1
        print(f"running {algorithm.__name__} from {model_path} on {args.env} ({args.backend}), {args.episodes} episode(s)")
        error_name = "joint error" if isinstance(env.unwrapped, AuboReachEnv) else "angle error"
        successes = 0
        interactive = sys.stdout.isatty()
        for episode in range(1, args.episodes + 1):
            started = time.monotonic()
            obs, info = env.reset(seed=args.seed + episode - 1)
            total, steps, done = 0.0, 0, False
            while not done:
                action, _ = model.predict(normalizer.normalize_obs(obs) if normalizer else obs, deterministic=True)
                obs, reward, terminated, truncated, info = env.step(action)
                total, steps, done = total + float(reward), steps + 1, terminated or truncated
                if interactive:
                    print(f"\repisode {episode}/{args.episodes}: step {steps}", end="", flush=True)
            final_error = float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))
            success = bool(info["is_success"])
            successes += success
            print(
                f"{chr(13) if interactive else ''}episode {episode}/{args.episodes}: success {int(success)}, final "
                f"{error_name} {final_error:.3f} rad, return {total:.1f}, {steps} steps, {time.monotonic() - started:.1f} s",
                flush=True,
            )
        print(f"success {successes}/{args.episodes} ({100.0 * successes / args.episodes:.0f} %)")
        return 0
    except KeyboardInterrupt:
        interrupted = True
        return 130
    finally:
        # Closing the env stops the arm (an empty trajectory) and leaves the topics.
        env.close()
        if interrupted and backend is None:
            print("\ninterrupted", file=sys.stderr)
        elif interrupted and backend is not None:
            sent = "stop command sent" if backend.stopped_on_close else "the stop could not be sent (robot unreachable)"
            print(f"\ninterrupted: {sent}, connection closed", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aubo-run-policy``; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes={args.episodes} must be >= 1")
    if not 0.0 < args.speed_scale <= 1.0:
        parser.error(f"--speed-scale={args.speed_scale} must be in (0, 1]: the share of the Aubo i5's velocity limits")
    if not args.timeout > 0:
        parser.error(f"--timeout={args.timeout} must be > 0 seconds")
    if args.num_threads is not None and args.num_threads < 1:
        parser.error(f"--num-threads={args.num_threads} must be >= 1")
    from aubo_envs.ros import CommandRefused, JointNameError, RobotConnectionError, RosUnavailableError

    try:
        return _run(args, parser)
    except _Failure as failure:
        print(f"aubo-run-policy: error: {failure}", file=sys.stderr)
        return failure.status
    except (RosUnavailableError, RobotConnectionError, CommandRefused, JointNameError) as error:
        print(f"aubo-run-policy: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # before the env existed: nothing moved
        print("\ninterrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
