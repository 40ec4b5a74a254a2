"""The package's top level: one version source, and public names imported on first use."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
import tomllib

import sb3_aacher


def test_the_version_is_pyprojects():
    pyproject = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert sb3_aacher.__version__ == version("sb3-aacher") == pyproject["project"]["version"]


def test_public_names_load_on_first_use_and_only_then():
    code = (
        "import sys, sb3_aacher, sb3_aacher.ga_targets.ddpg_her; light = 'torch' not in sys.modules; "
        "from sb3_aacher import AACHER, FastHerReplayBuffer; "
        "print(light, 'torch' in sys.modules, AACHER.__module__, FastHerReplayBuffer.__module__)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["True", "True", "sb3_aacher.aacher.aacher", "sb3_aacher.common.her_buffer"]


def test_every_public_name_resolves_and_a_wrong_one_is_an_attribute_error():
    assert {name for name in sb3_aacher.__all__ if name != "__version__"} <= set(dir(sb3_aacher))
    for name in sb3_aacher.__all__:
        assert getattr(sb3_aacher, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'ACHER'"):
        sb3_aacher.ACHER  # noqa: B018
