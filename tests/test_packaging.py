"""The wheel: every module, the MuJoCo assets and the zoo configs are in it, and aacher-zoo finds its configs there."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sb3_aacher", "ga_tune", "limo_py", "aubo_envs")


def test_the_wheel_ships_every_module_the_assets_and_the_zoo_configs(tmp_path: Path) -> None:
    # Build from a copy, so the checkout gets no build/ or egg-info.
    source = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in (*PACKAGES, "zoo_configs"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    build = subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(source)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("sb3_aacher-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())

    expected = {path.relative_to(ROOT).as_posix() for package in PACKAGES for path in (ROOT / package).rglob("*.py")}
    expected |= {path.relative_to(ROOT).as_posix() for path in (ROOT / "aubo_envs" / "assets").glob("*.xml")}
    expected |= {f"sb3_aacher/zoo_configs/{path.name}" for path in (ROOT / "zoo_configs").glob("*.yml")}
    expected |= {f"{package}/py.typed" for package in PACKAGES}  # PEP 561: the packages' type hints are for users
    assert expected - names == set()  # a package missing from pyproject's list would show up here

    # Installed from the wheel, away from the checkout, aacher-zoo's default configs are the shipped ones.
    site = tmp_path / "site"
    install = subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    probe = "from sb3_aacher import zoo; print(zoo.ZOO_CONFIGS, zoo.default_config('aacher'))"
    env = {**os.environ, "PYTHONPATH": str(site)}
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    configs, default = run.stdout.split()
    assert Path(configs) == site / "sb3_aacher" / "zoo_configs"
    assert Path(default).read_text() == (ROOT / "zoo_configs" / "aacher.yml").read_text()
