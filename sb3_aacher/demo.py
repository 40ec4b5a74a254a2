"""``aacher-demo``: train AACHER with HER on FetchReach-v4, report the success rate, save the model and a learning curve.

The built-in default behind ``make demo``; finishes in a few minutes on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def plot_learning_curve(timesteps: np.ndarray, success: np.ndarray, path: Path, title: str) -> None:
    """Mean test success against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.plot(timesteps, success, marker="o")
    ax.set_xlabel("env steps")
    ax.set_ylabel("test success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="aacher-demo", description=__doc__)
    parser.add_argument("--env", default="FetchReach-v4", help="goal-conditioned env id (default: FetchReach-v4)")
    parser.add_argument("--steps", type=int, default=3000, help="training env steps (default: 3000)")
    parser.add_argument("--n-actors", type=int, default=3, help="number of actors D (default: 3)")
    parser.add_argument("--n-critics", type=int, default=3, help="number of critics P (default: 3)")
    parser.add_argument("--eval-every", type=int, default=500, help="env steps between evaluations (default: 500)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="deterministic test episodes per evaluation")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--out", default="runs/demo", help="output folder for the model, curve data and PNG")
    parser.add_argument(
        "--num-threads", type=int, default=None, help="torch threads (default: OMP_NUM_THREADS if set, else 1)"
    )
    args = parser.parse_args(argv)
    for name in ("steps", "n_actors", "n_critics", "eval_every", "eval_episodes", "num_threads"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')}={getattr(args, name)} must be >= 1")

    os.environ.setdefault("MUJOCO_GL", "osmesa")
    import gymnasium as gym
    import gymnasium_robotics
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_aacher import AACHER, FastHerReplayBuffer
    from sb3_aacher.common.normalize import GoalVecNormalize
    from sb3_aacher.common.threads import set_torch_threads

    gym.register_envs(gymnasium_robotics)
    try:
        import aubo_envs  # noqa: F401  (registers the Aubo ids, so --env AuboReach-v0 works too)
    except ImportError:
        pass
    set_torch_threads(args.num_threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        gym.spec(args.env)
    except gym.error.Error as exc:
        print(f"aacher-demo: cannot make --env {args.env!r}: {exc}", file=sys.stderr)
        return 2
    # Running mean/std normalisation of observations and goals (clip 5), as the paper's DDPG+HER does.
    env = GoalVecNormalize(DummyVecEnv([lambda: gym.make(args.env)]), norm_obs=True, norm_reward=False, clip_obs=5.0)
    eval_env = GoalVecNormalize(
        DummyVecEnv([lambda: Monitor(gym.make(args.env))]), training=False, norm_obs=True, norm_reward=False, clip_obs=5.0
    )

    model = AACHER(
        "MultiInputPolicy",
        env,
        n_actors=args.n_actors,
        n_critics=args.n_critics,
        replay_buffer_class=FastHerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        learning_starts=300,
        gamma=0.95,
        clip_return=True,
        policy_kwargs=dict(net_arch=[256, 256, 256]),
        seed=args.seed,
    )
    evaluation = EvalCallback(
        eval_env,
        eval_freq=args.eval_every,
        n_eval_episodes=args.eval_episodes,
        log_path=str(out),
        deterministic=True,
        verbose=0,
    )
    print(f"Training AACHER A{args.n_actors}C{args.n_critics} + HER on {args.env} for {args.steps} steps")
    model.learn(args.steps, callback=evaluation, progress_bar=True)

    curve = np.load(out / "evaluations.npz")
    success = curve["successes"].mean(axis=1)
    model_path = out / "aacher_model.zip"
    model.save(model_path)
    env.save(str(out / "vecnormalize.pkl"))
    png = out / "learning_curve.png"
    plot_learning_curve(curve["timesteps"], success, png, f"AACHER A{args.n_actors}C{args.n_critics} + HER, {args.env}")
    print(f"Evaluation success rate after {model.num_timesteps} steps: {success[-1]:.2f} ({args.eval_episodes} episodes)")
    print(f"Model: {model_path} (observation statistics: {out / 'vecnormalize.pkl'})\nLearning curve: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
