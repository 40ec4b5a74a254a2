"""Fitness functions for the ga_tune tests, imported by worker processes through ``--python-path`` (this folder)."""

import math
import os
import signal
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def onemax_sleeping(params, seed):
    """OneMax after sleeping $GA_SLEEP seconds (none without it): slow in one process, quick in another."""
    time.sleep(float(os.environ.get("GA_SLEEP", "0")))
    return float(sum(params.values())), {}


def onemax_slow(params, seed):
    """OneMax that takes a little while, so that a run can be killed in the middle."""
    time.sleep(0.15)
    return float(sum(params.values())), {"seed": seed}


def misbehaving(params, seed):
    """Raise, return NaN, hang or die depending on the first two bits; OneMax otherwise."""
    mode = 2 * params["b0"] + params["b1"]
    if mode == 0:
        raise RuntimeError("deliberate failure")
    if mode == 1:
        return math.nan
    if mode == 2 and params["b2"]:
        time.sleep(60)
    if mode == 2 and not params["b2"]:
        os.kill(os.getpid(), signal.SIGKILL)
    return float(sum(params.values())), {}


class BonusOneMax:
    """A plug-in target: OneMax plus a constant, with its own flag and default space."""

    def __init__(self, bonus):
        self.bonus = bonus

    def __call__(self, params, seed):
        return float(sum(params.values())) + self.bonus, {}


def _plugin_arguments(parser):
    parser.add_argument("--bonus", type=float, default=0.0, help="added to the fitness")


def _plugin_space(**options):
    from ga_tune.benchmark_functions import bit_space

    return bit_space(4)


def _make_plugin():
    from ga_tune.targets.base import TargetSpec

    return TargetSpec(
        name="onemax_plugin",
        summary="OneMax plus a bonus",
        make=BonusOneMax,
        add_arguments=_plugin_arguments,
        default_space=_plugin_space,
    )


PLUGIN = _make_plugin()


def sleep_and_note_pid(params, seed):
    """Write this evaluation's process id into $GA_PID_DIR, then take a minute (a stand-in for a long training run)."""
    directory = os.environ["GA_PID_DIR"]
    with open(os.path.join(directory, f"{os.getpid()}.pid"), "w"):
        pass
    time.sleep(60)
    return 0.0, {}


def always_fails(params, seed):
    """A fitness with a mistake in it: every candidate fails the same way."""
    raise KeyError("learning_rte")


def linger_after_returning(params, seed):
    """Return at once, but leave a non-daemon thread that keeps the process from exiting for half a minute (as some
    libraries' threads do): the result must reach the tuner without waiting for the process to end."""
    import threading

    threading.Thread(target=time.sleep, args=(30,), daemon=False).start()
    return 1.0, {"pid": os.getpid()}


#: (choice, score) pairs, not a dict: 1 and True are one dict key
ACTIVATION_SCORE = [("relu", 3.0), ("tanh", 1.0), ("1", 2.0), (1, 0.5), (True, -1.0), (None, 0.0)]


def categorical_fitness(params, seed):
    """A fitness over a categorical gene whose choices are YAML scalars of every kind, plus an int gene."""
    choice = params["act"]
    score = next(v for k, v in ACTIVATION_SCORE if type(k) is type(choice) and k == choice)
    return score + params["n"], {"choice_type": type(choice).__name__}


def fails_on_even_seed(params, seed):
    """OneMax that fails whenever its seed is even: the same setting fails under one seed and not another."""
    if seed % 2 == 0:
        raise RuntimeError("deliberate failure of an even seed")
    return float(sum(params.values())), {}


def onemax_logging_starts(params, seed):
    """OneMax after $GA_SLEEP seconds that appends "start EVAL_KEY" and "end EVAL_KEY" lines to $GA_START_LOG (the
    key is the setting and seed, which identify an evaluation), so that a test can see what started when."""
    key = f"{seed}:{''.join(str(v) for v in params.values())}"
    with open(os.environ["GA_START_LOG"], "a") as log:
        log.write(f"start {key} {time.time()}\n")
    time.sleep(float(os.environ.get("GA_SLEEP", "0")))
    with open(os.environ["GA_START_LOG"], "a") as log:
        log.write(f"end {key} {time.time()}\n")
    return float(sum(params.values())), {}
