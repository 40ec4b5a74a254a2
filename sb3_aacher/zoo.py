"""``aacher-zoo``: rl-zoo3's own trainer, with AACHER and the baselines DDPG in its algorithm table.

rl-zoo3 has no plugin mechanism: its scripts look algorithms up in ``rl_zoo3.utils.ALGOS``. This entry point adds

- ``aacher``: :class:`sb3_aacher.AACHER`;
- ``ddpg_her``: :class:`sb3_aacher.presets.BaselinesDDPG` (baselines' DDPG+HER: AACHER with one actor and one critic,
  the action L2 penalty and the clipped target, the algorithm that ``ga-tune --target ddpg_her`` tunes and writes
  ``best.yaml`` for),

registers the Fetch and Aubo env ids, then hands the command line to ``rl_zoo3.cli``, so every rl-zoo3 flag works
(``train`` and ``enjoy`` get ``--num-threads 1``, or ``OMP_NUM_THREADS``, unless the command line sets it)::

    aacher-zoo train --algo aacher --env FetchPush-v4 -conf zoo_configs/aacher.yml --gym-packages aubo_envs
    aacher-zoo train --algo aacher --env FetchPush-v4   # -conf defaults to the shipped zoo_configs/aacher.yml
    aacher-zoo train --algo aacher --variant A20C20 --env FetchPush-v4 -conf zoo_configs/aacher.yml
    aacher-zoo enjoy --algo aacher --env FetchPush-v4 -f logs/

``normalize: ...`` in a config builds :class:`sb3_aacher.common.normalize.GoalVecNormalize` (the desired goal uses
the achieved goal's statistics, as baselines does). ``--variant A{D}C{P}`` is ours: it sets ``n_actors`` and
``n_critics`` on top of the config (rl-zoo3's
``-params n_actors:D n_critics:P``). rl-zoo3 is an optional extra (``pip install "sb3-aacher[zoo]"``); it imports
optuna, which the rest of the package never does. Note that rl-zoo3 itself ``eval``s some string values of its
YAML files (``policy_kwargs``, ``replay_buffer_kwargs``, ``normalize``) and of ``-params``: only use configs you trust.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

VARIANT = re.compile(r"^A(\d+)C(\d+)$")


def _shipped_configs() -> Path:
    """The project's ``zoo_configs/``: inside the package in a wheel (``sb3_aacher.zoo_configs``), beside it in a checkout."""
    installed = Path(__file__).resolve().parent / "zoo_configs"
    return installed if installed.is_dir() else Path(__file__).resolve().parents[1] / "zoo_configs"


ZOO_CONFIGS = _shipped_configs()
#: what ``train --algo X`` without ``-conf`` trains with (rl-zoo3 would look in its own folder, which has neither)
DEFAULT_CONFIGS = {"aacher": "aacher.yml", "ddpg_her": "ddpg_her.yml"}


def register_algorithms() -> None:
    """Add ``aacher`` and ``ddpg_her`` to rl-zoo3's algorithm table, its ``normalize`` to goal-aware, and
    ``FastHerReplayBuffer`` to the names a config's ``replay_buffer_class`` may use (idempotent).

    rl-zoo3 builds ``VecNormalize`` by name in its experiment manager; :class:`GoalVecNormalize` is the same for
    non-goal envs, and for goal envs keeps a fixed desired goal from collapsing HER's relabelled goals.
    """
    import rl_zoo3.exp_manager
    from rl_zoo3.utils import ALGOS

    from sb3_aacher import AACHER, FastHerReplayBuffer
    from sb3_aacher.common.normalize import GoalVecNormalize
    from sb3_aacher.presets import BaselinesDDPG

    ALGOS["aacher"] = AACHER
    ALGOS["ddpg_her"] = BaselinesDDPG
    rl_zoo3.exp_manager.VecNormalize = GoalVecNormalize
    # rl-zoo3 evals a config's replay_buffer_class in its experiment manager's namespace
    rl_zoo3.exp_manager.FastHerReplayBuffer = FastHerReplayBuffer


def register_envs() -> None:
    """Register the Fetch tasks (gymnasium-robotics) and the Aubo tasks, so their ids work without --gym-packages."""
    import gymnasium as gym
    import gymnasium_robotics

    import aubo_envs  # noqa: F401  (registers on import)

    gym.register_envs(gymnasium_robotics)


def expand_variant(argv: list[str]) -> list[str]:
    """Replace ``--variant A{D}C{P}`` by rl-zoo3's ``-params n_actors:D n_critics:P`` (merged with any ``-params``)."""
    if "--variant" not in argv:
        return list(argv)
    i = argv.index("--variant")
    if i + 1 >= len(argv):
        raise ValueError("--variant needs a value such as A10C10")
    match = VARIANT.match(argv[i + 1])
    if match is None or min(int(match[1]), int(match[2])) < 1:
        raise ValueError(f"--variant {argv[i + 1]!r} must look like A10C10 (D actors, P critics, both >= 1)")
    rest = argv[:i] + argv[i + 2 :]
    pairs = [f"n_actors:{int(match[1])}", f"n_critics:{int(match[2])}"]
    for flag in ("-params", "--hyperparams"):
        if flag in rest:
            j = rest.index(flag)
            return rest[: j + 1] + pairs + rest[j + 1 :]
    return [*rest, "-params", *pairs]


def add_default_config(argv: list[str]) -> list[str]:
    """Add ``-conf zoo_configs/<algo>.yml`` to ``train --algo aacher|ddpg_her`` when no config file is given."""
    given = any(arg in ("-conf", "--conf-file") or arg.startswith("--conf-file=") for arg in argv)
    if not argv or argv[0] != "train" or given:
        return list(argv)
    algo = next((arg.split("=", 1)[1] for arg in argv if arg.startswith("--algo=")), None)
    if algo is None and "--algo" in argv[:-1]:
        algo = argv[argv.index("--algo") + 1]
    if algo not in DEFAULT_CONFIGS:
        return list(argv)
    path = ZOO_CONFIGS / DEFAULT_CONFIGS[algo]
    if not path.is_file():
        raise ValueError(
            f"--algo {algo} needs a config file and {path} does not exist (this install lacks the shipped zoo_configs/); "
            f"pass -conf path/to/{DEFAULT_CONFIGS[algo]} from the project's zoo_configs/ folder"
        )
    return [*argv, "-conf", str(path)]


def add_num_threads(argv: list[str]) -> list[str]:
    """Add rl-zoo3's ``--num-threads N`` to ``train``/``enjoy`` when the user gave none: N is ``OMP_NUM_THREADS`` if
    set, else 1 (rl-zoo3's own default is torch's, one thread per core, which collapses throughput here)."""
    from sb3_aacher.common.threads import torch_threads

    given = any(arg == "--num-threads" or arg.startswith("--num-threads=") for arg in argv)
    if not argv or argv[0] not in ("train", "enjoy") or given:
        return list(argv)
    return [*argv, "--num-threads", str(torch_threads())]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        import rl_zoo3.cli
    except ImportError as exc:
        print(f"aacher-zoo needs the zoo extra ({exc}): pip install 'sb3-aacher[zoo]'", file=sys.stderr)
        return 2
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    try:
        argv = add_num_threads(add_default_config(expand_variant(argv)))
    except ValueError as exc:
        print(f"aacher-zoo: {exc}", file=sys.stderr)
        return 2
    register_algorithms()
    register_envs()
    sys.argv = ["rl_zoo3", *argv]
    rl_zoo3.cli.main()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
