"""rl-zoo3 glue: the shipped YAML configs, --variant, and real rl-zoo3 training runs through aacher-zoo."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sb3_aacher import AACHER, zoo
from sb3_aacher.presets import BaselinesDDPG
from sb3_aacher.zoo import add_default_config, expand_variant

CONFIGS = Path(__file__).resolve().parents[2] / "zoo_configs"
# Keys rl-zoo3 consumes itself rather than passing to the algorithm.
ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_wrapper", "frame_stack", "callback", "vec_env_wrapper"}


def test_expand_variant():
    assert expand_variant(["train", "--variant", "A20C5"]) == ["train", "-params", "n_actors:20", "n_critics:5"]
    assert expand_variant(["train", "-params", "gamma:0.9", "--variant", "A1C1"]) == [
        "train",
        "-params",
        "n_actors:1",
        "n_critics:1",
        "gamma:0.9",
    ]
    assert expand_variant(["train", "--env", "X"]) == ["train", "--env", "X"]
    for bad in ("A0C3", "10x10", "A3"):
        with pytest.raises(ValueError, match="must look like A10C10"):
            expand_variant(["train", "--variant", bad])


def _accepted_keywords(cls) -> set[str]:
    names = set()
    for klass in cls.__mro__:
        if "__init__" in vars(klass):
            names |= set(inspect.signature(klass.__init__).parameters)
    return names


@pytest.mark.parametrize(
    "name,algo",
    [
        ("aacher.yml", AACHER),
        ("aacher_tuned.yml", AACHER),
        ("ddpg_her.yml", BaselinesDDPG),
        ("ddpg_her_ga.yml", BaselinesDDPG),
    ],
)
def test_configs_name_only_real_keywords_and_registered_envs(name, algo):
    import gymnasium as gym

    import aubo_envs  # noqa: F401

    config = yaml.safe_load((CONFIGS / name).read_text())
    accepted = _accepted_keywords(algo)
    for env_id, hyperparams in config.items():
        gym.spec(env_id)  # raises for an unknown id
        unknown = set(hyperparams) - ZOO_KEYS - accepted
        assert not unknown, f"{name}:{env_id} has keys {algo.__name__} does not take: {unknown}"


def test_ga_values_of_table_3_1_use_sb3_tau():
    config = yaml.safe_load((CONFIGS / "ddpg_her_ga.yml").read_text())
    assert config["FetchPush-v4"]["tau"] == pytest.approx(1 - 0.484)
    assert config["AuboReach-v0"]["gamma"] == 0.988 and config["AuboReach-v0"]["random_eps"] == 0.912


def _zoo(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "sb3_aacher.zoo", "train", *args, "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def test_aacher_zoo_trains_a_variant(tmp_path):
    run = _zoo(
        ["--algo", "aacher", "--env", "FetchReach-v4", "-conf", str(CONFIGS / "aacher.yml"), "--variant", "A2C3", "-n", "200"],
        tmp_path,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    import gymnasium as gym

    # SB3 needs an env to load a model with HerReplayBuffer.
    model = AACHER.load(tmp_path / "aacher" / "FetchReach-v4_1" / "FetchReach-v4.zip", env=gym.make("FetchReach-v4"))
    assert (model.n_actors, model.n_critics) == (2, 3)
    assert model.num_timesteps == 200
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_aacher.common.normalize import GoalVecNormalize

    stats = VecNormalize.load(tmp_path / "aacher" / "FetchReach-v4_1" / "FetchReach-v4" / "vecnormalize.pkl", model.get_env())
    assert isinstance(stats, GoalVecNormalize)  # rl-zoo3 normalised with the goal-aware wrapper


def test_ga_best_yaml_trains_directly_with_rl_zoo(tmp_path):
    """best.yaml of the ddpg_her target, as ga-tune writes it, is a valid rl-zoo3 config for --algo ddpg_her."""
    from ga_tune.targets.ddpg_her import TARGET

    fitness = TARGET.make(**{**TARGET.option_defaults(), "env": "AuboReachFixed-v0"})
    params = {"polyak": 0.9, "gamma": 0.95, "critic_lr": 0.002, "actor_lr": 0.0005, "random_eps": 0.2, "noise_eps": 0.3}
    best = tmp_path / "best.yaml"
    best.write_text(yaml.safe_dump(fitness.best_config(params)))
    run = _zoo(["--algo", "ddpg_her", "--env", "AuboReachFixed-v0", "-conf", str(best), "-n", "200"], tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    import gymnasium as gym

    path = tmp_path / "ddpg_her" / "AuboReachFixed-v0_1" / "AuboReachFixed-v0.zip"
    model = BaselinesDDPG.load(path, env=gym.make("AuboReachFixed-v0"))
    assert model.tau == pytest.approx(0.1) and model.critic_learning_rate == 0.002 and model.random_eps == 0.2


def test_bad_variant_exits_2():
    run = subprocess.run([sys.executable, "-m", "sb3_aacher.zoo", "train", "--variant", "B2"], capture_output=True, text=True)
    assert run.returncode == 2 and "must look like A10C10" in run.stderr


def test_train_without_conf_uses_the_projects_config_or_says_where_it_is(tmp_path, monkeypatch):
    argv = ["train", "--algo", "aacher", "--env", "FetchPush-v4"]
    assert add_default_config(argv) == [*argv, "-conf", str(CONFIGS / "aacher.yml")]
    assert add_default_config(["train", "--algo=ddpg_her"])[-1] == str(CONFIGS / "ddpg_her.yml")
    given = ([*argv, "-conf", "mine.yml"], [*argv, "--conf-file=mine.yml"])
    for unchanged in (*given, ["train", "--algo", "ppo"], ["enjoy", "--algo", "aacher"]):
        assert add_default_config(unchanged) == unchanged
    monkeypatch.setattr(zoo, "ZOO_CONFIGS", tmp_path)  # an install without the shipped configs
    with pytest.raises(ValueError, match="pass -conf path/to/aacher.yml"):
        add_default_config(argv)
    assert zoo.main(argv) == 2
