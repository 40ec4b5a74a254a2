"""``aacher-zoo``: rl-zoo3's own scripts, with AACHER and baselines' DDPG+HER added.

rl-zoo3 has no plugin mechanism: its scripts look algorithms up in ``rl_zoo3.utils.ALGOS`` and Optuna samplers in
``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``, and build their command lines with ``argparse.ArgumentParser()``
inside ``train()`` and ``enjoy()``. :func:`install` therefore

- adds ``aacher`` (:class:`sb3_aacher.AACHER`) and ``ddpg_her`` (:class:`sb3_aacher.presets.BaselinesDDPG`) to
  ``ALGOS``, and their samplers (:mod:`sb3_aacher.zoo_hyperparams`) for ``-optimize``;
- makes a config's ``normalize`` build :class:`~sb3_aacher.common.normalize.GoalVecNormalize` and lets its
  ``replay_buffer_class`` name ``FastHerReplayBuffer``;
- gives rl-zoo3's ``train`` the parser :class:`TrainParser` (``enjoy``: :class:`EnjoyParser`), rl-zoo3's own
  arguments plus ours: ``--variant``, ``-conf`` defaulting to the shipped config, ``--num-threads`` defaulting to
  one thread. They act on the parsed arguments, never on the raw command line, so every spelling that argparse
  accepts works (``-conf=X``, ``--conf X``, ``--variant=A2C3``, ...).

:func:`main` then registers the Fetch and Aubo env ids and runs ``rl_zoo3.cli``. rl-zoo3 is an optional extra
(``pip install "sb3-aacher[zoo]"``) that imports optuna: this module imports it only when it runs, and no other
module of the package imports it. rl-zoo3 ``eval``s some string values of its YAML files (``policy_kwargs``,
``replay_buffer_kwargs``, ``normalize``) and of ``-params``: only use configs you trust.
"""

from __future__ import annotations

import argparse
import re
import sys
import types
from pathlib import Path
from typing import Any, NoReturn

import yaml

from sb3_aacher.common.threads import torch_threads

VARIANT = re.compile(r"^A(\d+)C(\d+)$")
#: rl_zoo3.cli's scripts
SCRIPTS = ("train", "enjoy", "plot_train", "plot_from_file", "all_plots")


def _shipped_configs() -> Path:
    """The project's ``zoo_configs/``: inside the package in a wheel (``sb3_aacher.zoo_configs``), beside it in a checkout."""
    installed = Path(__file__).resolve().parent / "zoo_configs"
    return installed if installed.is_dir() else Path(__file__).resolve().parents[1] / "zoo_configs"


ZOO_CONFIGS = _shipped_configs()
#: what ``train --algo X`` without ``-conf`` trains with (rl-zoo3 would look in its own folder, which has neither)
DEFAULT_CONFIGS = {"aacher": "aacher.yml", "ddpg_her": "ddpg_her.yml"}

HELP = f"""\
usage: aacher-zoo {{{",".join(SCRIPTS)}}} [options]

rl-zoo3's scripts (train, enjoy, plots) with two more algorithms; every rl-zoo3 option works.

  --algo aacher    AACHER: DDPG+HER with D actors and P critics whose outputs are averaged (sb3_aacher.AACHER)
  --algo ddpg_her  OpenAI baselines' DDPG+HER (sb3_aacher.presets.BaselinesDDPG): AACHER with one actor and one
                   critic, the L2 penalty on actions and the TD target clipped to [-1/(1-gamma), 0]; the
                   algorithm that ga-tune --target ddpg_her tunes and writes best.yaml for

train, beyond rl-zoo3 (aacher-zoo train --help lists every option):
  -conf FILE          rl-zoo3 YAML; without it --algo aacher uses {ZOO_CONFIGS / DEFAULT_CONFIGS["aacher"]}
                      (the dissertation's A10C10 setup) and --algo ddpg_her {DEFAULT_CONFIGS["ddpg_her"]} beside it
                      (baselines' defaults); both under the authors' schedule, one target update per cycle
  --variant A{{D}}C{{P}}  D actors and P critics on top of the config (--algo aacher)
  --num-threads N     torch threads (default: OMP_NUM_THREADS if set, else 1)
  -optimize           rl-zoo3's Optuna search over ga-tune's six genes (polyak, gamma, critic_lr, actor_lr,
                      random_eps, noise_eps), to compare it with ga-tune on the same budget
  -tb DIR             TensorBoard logs

examples:
  aacher-zoo train --algo aacher --env FetchPush-v4 --variant A20C20
  aacher-zoo train --algo ddpg_her --env AuboReach-v0 -conf zoo_configs/ddpg_her_ga.yml
  aacher-zoo train --algo aacher --env FetchReach-v4 -optimize --n-trials 20 -n 20000 --no-optim-plots
  aacher-zoo enjoy --algo aacher --env FetchPush-v4 -f logs/

rl-zoo3 evaluates some strings of a config (policy_kwargs, replay_buffer_kwargs, normalize) and of -params: use
only configs you trust. Needs the zoo extra: pip install "sb3-aacher[zoo]"."""


def parse_variant(value: str) -> tuple[int, int]:
    """``"A20C5"`` -> ``(20, 5)``: D actors and P critics, both at least 1.

    :param value: the ``--variant`` text
    """
    match = VARIANT.match(value)
    if match is None or min(int(match[1]), int(match[2])) < 1:
        raise argparse.ArgumentTypeError(f"{value!r} must look like A10C10 (D actors, P critics, both >= 1)")
    return int(match[1]), int(match[2])


def default_config(algo: str) -> Path | None:
    """The shipped config that ``train --algo algo`` uses without ``-conf`` (``None``: rl-zoo3's own).

    :param algo: the ``--algo`` value
    """
    return ZOO_CONFIGS / DEFAULT_CONFIGS[algo] if algo in DEFAULT_CONFIGS else None


class EnjoyParser(argparse.ArgumentParser):
    """rl-zoo3's ``enjoy`` parser, and the base of :class:`TrainParser`: its errors are one line, and
    ``--num-threads`` defaults to :func:`~sb3_aacher.common.threads.torch_threads` (rl-zoo3's default is torch's, one
    thread per core, which collapses throughput beside other processes)."""

    script = "enjoy"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("prog", f"aacher-zoo {self.script}")
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        if "--num-threads" in args:  # None marks "not given": an explicit -1 still means torch's own default
            kwargs.update(default=None, help="torch threads; default OMP_NUM_THREADS if set, else 1 (-1: torch's own)")
        return super().add_argument(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        # rl-zoo3's usage runs to 20 lines, which would bury the one line that matters
        self.exit(2, f"{self.prog}: error: {message}\n({self.prog} --help lists the options)\n")

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> tuple[argparse.Namespace, list[str]]:  # type: ignore[override]
        parsed, extras = super().parse_known_args(args, namespace)
        self.finish(parsed)
        return parsed, extras

    def finish(self, args: argparse.Namespace) -> None:
        """Fill in aacher-zoo's defaults, or exit through :meth:`error` naming the problem.

        :param args: the arguments as rl-zoo3's own parser read them
        """
        if getattr(args, "num_threads", -1) is None:
            args.num_threads = torch_threads()


class TrainParser(EnjoyParser):
    """rl-zoo3's ``train`` parser, plus ``--variant`` and the shipped ``-conf`` of ``aacher`` and ``ddpg_her``."""

    script = "train"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.add_argument(
            "--variant",
            type=parse_variant,
            metavar="A{D}C{P}",
            help="D actors and P critics on top of the config, e.g. A20C20 (--algo aacher)",
        )

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        if "--conf-file" in args:
            shipped = ", ".join(f"{name} for --algo {algo}" for algo, name in DEFAULT_CONFIGS.items())
            kwargs["help"] = f"{kwargs.get('help', '')} Without it: {ZOO_CONFIGS}/ ({shipped})."
        return super().add_argument(*args, **kwargs)

    def finish(self, args: argparse.Namespace) -> None:
        super().finish(args)
        path = default_config(args.algo)
        if args.conf_file is None and path is not None:
            if not path.is_file():
                self.error(
                    f"--algo {args.algo} needs a config file and {path} does not exist (this install lacks the shipped "
                    f"zoo_configs/); pass -conf path/to/{DEFAULT_CONFIGS[args.algo]} from the project's zoo_configs/ folder"
                )
            args.conf_file = str(path)
        self._check_config(args)
        if args.variant is not None:
            self._apply_variant(args)

    def _check_config(self, args: argparse.Namespace) -> None:
        """A YAML ``-conf`` must exist and have a section for ``--env`` (rl-zoo3 would raise deep inside)."""
        path = args.conf_file
        if path is None or not path.endswith((".yml", ".yaml")):
            return  # rl-zoo3's own folder, or a Python file or package: rl-zoo3 loads those
        if not Path(path).is_file():
            self.error(f"-conf {path}: no such file")
        try:
            sections = yaml.safe_load(Path(path).read_text()) or {}
        except yaml.YAMLError as exc:
            self.error(f"-conf {path} is not valid YAML: {exc}")
        env_id = args.env.split(":")[-1]  # rl-zoo3 allows module:EnvId
        if not isinstance(sections, dict):
            self.error(f"-conf {path} must map env ids to hyperparameters, got {type(sections).__name__}")
        if not {env_id, "default", "atari"} & set(sections):
            self.error(
                f"-conf {path} has no section for --env {env_id} (it has {', '.join(map(str, sections)) or 'none'}): "
                "add one, or choose one of those envs"
            )

    def _apply_variant(self, args: argparse.Namespace) -> None:
        """``--variant A{D}C{P}`` is ``-params n_actors:D n_critics:P``; giving both for one key is ambiguous."""
        n_actors, n_critics = args.variant
        variant = f"A{n_actors}C{n_critics}"
        if args.algo != "aacher":
            self.error(f"--variant {variant} sets AACHER's actors and critics: use it with --algo aacher, not {args.algo}")
        params = dict(args.hyperparams or {})
        for key, value in (("n_actors", n_actors), ("n_critics", n_critics)):
            if key in params and params[key] != value:
                self.error(f"--variant {variant} and -params {key}:{params[key]} both set {key}: give one")
            params[key] = value
        args.hyperparams = params
        args.variant = variant  # rl-zoo3 writes the arguments to args.yml: keep the text


def _argparse_with(parser: type[argparse.ArgumentParser]) -> types.ModuleType:
    """A copy of the ``argparse`` module whose ``ArgumentParser`` is ``parser``, for one rl-zoo3 script to see."""
    shim = types.ModuleType("argparse", argparse.__doc__)
    shim.__dict__.update({k: v for k, v in vars(argparse).items() if not k.startswith("__")})
    shim.__dict__["ArgumentParser"] = parser
    return shim


def register_algorithms() -> None:
    """Add ``aacher`` and ``ddpg_her`` to rl-zoo3's algorithm table with their Optuna samplers, its ``normalize`` to
    goal-aware, and ``FastHerReplayBuffer`` to the names a config's ``replay_buffer_class`` may use (idempotent).

    rl-zoo3 builds ``VecNormalize`` by name in its experiment manager; :class:`GoalVecNormalize` is the same for
    non-goal envs, and for goal envs keeps a fixed desired goal from collapsing HER's relabelled goals.
    """
    import rl_zoo3.exp_manager
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    from sb3_aacher import AACHER, FastHerReplayBuffer
    from sb3_aacher.common.normalize import GoalVecNormalize
    from sb3_aacher.presets import BaselinesDDPG
    from sb3_aacher.zoo_hyperparams import CONVERTERS, SAMPLERS

    ALGOS["aacher"] = AACHER
    ALGOS["ddpg_her"] = BaselinesDDPG
    HYPERPARAMS_SAMPLER.update(SAMPLERS)
    HYPERPARAMS_CONVERTER.update(CONVERTERS)
    # a subclass in place of rl-zoo3's name, on purpose
    rl_zoo3.exp_manager.VecNormalize = GoalVecNormalize  # type: ignore[misc, assignment]
    # rl-zoo3 evals a config's replay_buffer_class in its experiment manager's namespace
    rl_zoo3.exp_manager.FastHerReplayBuffer = FastHerReplayBuffer  # type: ignore[attr-defined]


def install() -> None:
    """Everything aacher-zoo adds to rl-zoo3 (idempotent): :func:`register_algorithms` and the two parsers."""
    import rl_zoo3.enjoy
    import rl_zoo3.train

    register_algorithms()
    for module, parser in ((rl_zoo3.train, TrainParser), (rl_zoo3.enjoy, EnjoyParser)):
        if not isinstance(vars(module).get("argparse"), types.ModuleType):
            raise RuntimeError(f"{module.__name__} no longer imports argparse as a module; aacher-zoo supports rl-zoo3 2.x")
        module.argparse = _argparse_with(parser)  # type: ignore[attr-defined]


def register_envs() -> None:
    """Register the Fetch tasks (gymnasium-robotics) and the Aubo tasks, so their ids work without --gym-packages."""
    import gymnasium as gym
    import gymnasium_robotics

    import aubo_envs  # noqa: F401  (registers on import)

    gym.register_envs(gymnasium_robotics)


def main(argv: list[str] | None = None) -> int:
    """Run ``aacher-zoo SCRIPT [options]``; returns the exit status (2 for a bad command line).

    :param argv: the arguments after the program name (default ``sys.argv[1:]``)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(HELP)
        return 0
    if argv[0] not in SCRIPTS:
        print(f"aacher-zoo: unknown script {argv[0]!r}: use one of {', '.join(SCRIPTS)} (aacher-zoo --help)", file=sys.stderr)
        return 2
    try:
        import rl_zoo3.cli
    except ImportError as exc:
        print(f"aacher-zoo needs the zoo extra ({exc}): pip install 'sb3-aacher[zoo]'", file=sys.stderr)
        return 2
    install()
    register_envs()
    sys.argv = ["aacher-zoo", *argv]  # rl_zoo3.cli drops the script name
    try:
        rl_zoo3.cli.main()
    except SystemExit as exc:  # argparse's errors and --help: their status, without a traceback
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        raise
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
