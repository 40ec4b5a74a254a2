"""The one exception type that means "the user's input is wrong" (the CLI prints it and exits with code 2), and the
reading of YAML input into it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A bad flag, config key, gene spec, target option or run file. The message names the problem and the fix."""


def read_yaml(path: str | Path, *, what: str = "") -> Any:
    """The YAML document in ``path``; an unreadable file or a syntax error is a one-line :class:`ConfigError`.

    :param what: how the message names the file (``"--space"``); default: its path only
    """
    name = f"{what} {str(path)!r}" if what else repr(str(path))
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise ConfigError(f"cannot read {name}: {error.strerror or error}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(getattr(error, "problem", None) or error).split())
        raise ConfigError(f"{name} is not valid YAML{where}: {problem}; fix the file") from None
