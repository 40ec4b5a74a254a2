"""The ``python`` target: a function the user writes, ``module:function``.

The function is called as ``function(params, seed)`` and returns the fitness (a float, maximised) or a
``(fitness, metrics)`` pair. It runs in the worker processes, which import ``module`` with ``--python-path``
(default: the directory ga-tune was started in) at the front of ``sys.path``.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from typing import Any

from ga_tune.errors import ConfigError
from ga_tune.targets.base import Params, TargetSpec


class PythonFunction:
    """A picklable reference to ``module:function``, imported where it is called.

    :param function: ``"package.module:function"``
    :param python_path: directory put first on ``sys.path`` before importing the module
    """

    def __init__(self, *, function: str, python_path: str = ".") -> None:
        if not isinstance(function, str) or function.count(":") != 1 or not all(function.split(":")):
            raise ConfigError(f"function={function!r} must look like 'package.module:function'")
        self.function = function
        self.python_path = os.path.abspath(python_path)
        self.load()  # fail now, not in every worker

    def load(self) -> Callable[..., Any]:
        if self.python_path not in sys.path:
            sys.path.insert(0, self.python_path)
        module_name, name = self.function.split(":")
        try:
            function = getattr(importlib.import_module(module_name), name)
        except (ImportError, AttributeError) as error:
            raise ConfigError(f"cannot load --function {self.function!r} (python path {self.python_path}): {error}") from None
        if not callable(function):
            raise ConfigError(f"--function {self.function!r} is a {type(function).__name__}, not a function")
        return function

    def __call__(self, params: Params, seed: int) -> tuple[float, dict[str, Any]]:
        result = self.load()(dict(params), seed)
        if isinstance(result, tuple):
            fitness, metrics = result
            return float(fitness), dict(metrics)
        return float(result), {}


def _add_arguments(parser: Any) -> None:
    parser.add_argument(
        "--function", default=None, help="the fitness function, 'package.module:function', called as f(params, seed)"
    )
    parser.add_argument("--python-path", default=".", help="directory to import --function's module from (default: .)")


def _make(*, function: str | None, python_path: str) -> PythonFunction:
    if function is None:
        raise ConfigError("--target python needs --function package.module:function")
    return PythonFunction(function=function, python_path=python_path)


TARGET = TargetSpec(
    name="python",
    summary="a Python function module:function(params, seed) -> fitness; needs --function and --space",
    make=_make,
    add_arguments=_add_arguments,
)
