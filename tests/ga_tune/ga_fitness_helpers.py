"""Fitness functions for the ga_tune tests, imported by worker processes through ``--python-path`` (this folder)."""

import math
import os
import signal
import time

HERE = os.path.dirname(os.path.abspath(__file__))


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
