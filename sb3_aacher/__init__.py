"""sb3-aacher: AACHER (multi-actor multi-critic DDPG + HER) and DDPG+HER helpers for Stable-Baselines3.

The names below are imported on first use (PEP 562), so that importing a light submodule, such as the GA targets
that ``ga-tune`` loads at start-up, does not pull in torch and SB3.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sb3_aacher.aacher import AACHER
    from sb3_aacher.common.her_buffer import FastHerReplayBuffer
    from sb3_aacher.exploration import RandomActionMixin, RandomEpsDDPG, with_random_actions

#: public name -> the module that defines it
_LAZY = {
    "AACHER": "sb3_aacher.aacher",
    "FastHerReplayBuffer": "sb3_aacher.common.her_buffer",
    "RandomActionMixin": "sb3_aacher.exploration",
    "RandomEpsDDPG": "sb3_aacher.exploration",
    "with_random_actions": "sb3_aacher.exploration",
}

__all__ = ["AACHER", "FastHerReplayBuffer", "RandomActionMixin", "RandomEpsDDPG", "__version__", "with_random_actions"]

try:  # pyproject.toml is the one source of the version
    __version__ = version("sb3-aacher")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'sb3_aacher' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value  # later lookups skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
