"""rl-zoo3 glue: the shipped YAML configs, aacher-zoo's arguments in every spelling, and real rl-zoo3 runs in-process.

The runs go through ``zoo.main``, rl-zoo3's own trainer, Optuna and SB3, in this process (a subprocess would add
seconds of imports each): with a tiny config, a run takes a fraction of a second.
"""

from __future__ import annotations

import argparse
import inspect
import pickle
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import optuna
import pytest
import torch as th
import yaml

from sb3_aacher import AACHER, zoo
from sb3_aacher.presets import BaselinesDDPG

CONFIGS = Path(__file__).resolve().parents[2] / "zoo_configs"
# Keys rl-zoo3 consumes itself rather than passing to the algorithm.
ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_wrapper", "frame_stack", "callback", "vec_env_wrapper"}
GENES = {"polyak", "gamma", "critic_lr", "actor_lr", "random_eps", "noise_eps"}
#: a FetchReach config that collects a few steps and takes no gradient step; the shipped aacher.yml has other values
TINY = {
    "n_timesteps": 20,
    "policy": "MultiInputPolicy",
    "n_actors": 2,
    "n_critics": 1,
    "gamma": 0.5,
    "buffer_size": 200,
    "batch_size": 16,
    "learning_starts": 1000,
    "replay_buffer_class": "FastHerReplayBuffer",
    "policy_kwargs": "dict(net_arch=[8])",
}


def _accepted_keywords(cls) -> set[str]:
    names = set()
    for klass in cls.__mro__:
        if "__init__" in vars(klass):
            names |= set(inspect.signature(klass.__init__).parameters)
    return names


def write_config(path: Path, env_id: str = "FetchReach-v4", **overrides) -> Path:
    path.write_text(yaml.safe_dump({env_id: {**TINY, **overrides}}))
    return path


def saved_config(logs: Path, algo: str, env_id: str, run: int = 1) -> dict:
    """The hyperparameters rl-zoo3 read, as it saved them beside the model (an OrderedDict, hence the loader)."""
    text = (logs / algo / f"{env_id}_{run}" / env_id / "config.yml").read_text()
    return dict(yaml.load(text, Loader=yaml.UnsafeLoader))


@pytest.fixture
def train(tmp_path, monkeypatch):
    """``aacher-zoo train ARGS -f LOGS``, run in this process; restores the argv and torch threads it sets."""
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    threads = th.get_num_threads()
    logs = tmp_path / "logs"

    def run(args: list[str]) -> int:
        return zoo.main(["train", *args, "-f", str(logs), "--eval-freq", "-1", "--seed", "0", "--verbose", "0"])

    run.logs = logs
    yield run
    th.set_num_threads(threads)


def test_parse_variant():
    assert zoo.parse_variant("A20C5") == (20, 5)
    for bad in ("A0C3", "10x10", "A3", "a2c2"):
        with pytest.raises(argparse.ArgumentTypeError, match="must look like A10C10"):
            zoo.parse_variant(bad)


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


@pytest.mark.parametrize(
    "spelling", [["-conf", "{}"], ["-conf={}"], ["--conf-file", "{}"], ["--conf-file={}"], ["--conf", "{}"], ["--conf={}"]]
)
def test_the_users_conf_file_is_the_one_trained_in_every_spelling_argparse_accepts(spelling, train, tmp_path):
    mine = write_config(tmp_path / "my.yml")
    assert train(["--algo", "aacher", "--env", "FetchReach-v4", *(part.format(mine) for part in spelling)]) == 0
    assert saved_config(train.logs, "aacher", "FetchReach-v4") == TINY
    model = AACHER.load(train.logs / "aacher" / "FetchReach-v4_1" / "FetchReach-v4.zip", env=gym.make("FetchReach-v4"))
    assert (model.n_actors, model.n_critics, model.gamma, model.num_timesteps) == (2, 1, 0.5, 20)


def test_without_conf_the_shipped_config_trains_with_the_variant_goal_normaliser_and_tensorboard(train, tmp_path):
    from sb3_aacher.common.normalize import GoalVecNormalize

    tensorboard = tmp_path / "tb"
    smaller = ["-params", "buffer_size:1000", "gradient_steps:3"]  # SB3's HER buffer takes seconds to build a 10^6 one
    args = ["--algo", "aacher", "--env", "FetchReach-v4", "--variant=A2C3", *smaller, "-n", "200", "-tb", str(tensorboard)]
    assert train(args) == 0
    shipped = yaml.safe_load((CONFIGS / "aacher.yml").read_text())["FetchReach-v4"]
    expected = {**shipped, "n_actors": 2, "n_critics": 3, "buffer_size": 1000, "gradient_steps": 3}
    assert saved_config(train.logs, "aacher", "FetchReach-v4") == expected
    run = train.logs / "aacher" / "FetchReach-v4_1"
    model = AACHER.load(run / "FetchReach-v4.zip", env=gym.make("FetchReach-v4"))
    assert (model.n_actors, model.n_critics, model.num_timesteps, model.target_update_interval) == (2, 3, 200, 15)
    with open(run / "FetchReach-v4" / "vecnormalize.pkl", "rb") as file:
        assert isinstance(pickle.load(file), GoalVecNormalize)  # rl-zoo3 normalised with the goal-aware wrapper

    # 200 steps are 4 episodes, SB3's off-policy log interval: one dump, with the losses of the first updates.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = tensorboard.glob("FetchReach-v4/AACHER_1/events.out.tfevents.*")
    accumulator = EventAccumulator(str(events))
    accumulator.Reload()
    assert {"rollout/ep_rew_mean", "rollout/success_rate", "train/critic_loss", "train/actor_loss"} <= set(
        accumulator.Tags()["scalars"]
    )
    (reward,) = accumulator.Scalars("rollout/ep_rew_mean")
    assert reward.step == 200 and -50.0 <= reward.value <= 0.0  # FetchReach: -1 per step until the goal


@pytest.mark.parametrize(
    "extra,threads", [([], 1), (["--num-threads", "2"], 2), (["--num-threads=2"], 2), (["--num", "2"], 2), (["--nu=2"], 2)]
)
def test_one_torch_thread_unless_asked_in_any_spelling(extra, threads, train, tmp_path, monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    th.set_num_threads(3)
    assert train(["--algo", "aacher", "--env", "FetchReach-v4", "-conf", str(write_config(tmp_path / "my.yml")), *extra]) == 0
    assert th.get_num_threads() == threads
    args = yaml.load((train.logs / "aacher" / "FetchReach-v4_1" / "FetchReach-v4" / "args.yml").read_text(), yaml.UnsafeLoader)
    assert args["num_threads"] == threads


@pytest.mark.parametrize("extra,threads", [([], 1), (["--num=2"], 2)])
def test_enjoy_plays_a_trained_model_with_one_thread_unless_asked(extra, threads, train, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert train(["--algo", "aacher", "--env", "FetchReach-v4", "-conf", str(write_config(tmp_path / "my.yml"))]) == 0
    th.set_num_threads(3)
    enjoy = ["enjoy", "--algo", "aacher", "--env", "FetchReach-v4", "-f", str(train.logs), "--exp-id", "1", "-n", "60"]
    assert zoo.main([*enjoy, "--no-render", *extra]) == 0
    assert th.get_num_threads() == threads
    assert "Episode Length 50" in capsys.readouterr().out  # it played a whole FetchReach episode


def test_omp_num_threads_sets_the_default(train, tmp_path, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert train(["--algo", "aacher", "--env", "FetchReach-v4", "-conf", str(write_config(tmp_path / "my.yml"))]) == 0
    assert th.get_num_threads() == 2


def test_ga_best_yaml_trains_directly_with_rl_zoo(train, tmp_path):
    """best.yaml of the ddpg_her target, as ga-tune writes it, is a valid rl-zoo3 config for --algo ddpg_her."""
    from sb3_aacher.ga_targets.ddpg_her import TARGET

    fitness = TARGET.make(**{**TARGET.option_defaults(), "env": "AuboReachFixed-v0"})
    params = {"polyak": 0.9, "gamma": 0.95, "critic_lr": 0.002, "actor_lr": 0.0005, "random_eps": 0.2, "noise_eps": 0.3}
    best = tmp_path / "best.yaml"
    best.write_text(yaml.safe_dump(fitness.best_config(params)))
    smaller = ["-params", "buffer_size:1000", "gradient_steps:2"]
    assert train(["--algo", "ddpg_her", "--env", "AuboReachFixed-v0", "-conf", str(best), *smaller, "-n", "200"]) == 0
    path = train.logs / "ddpg_her" / "AuboReachFixed-v0_1" / "AuboReachFixed-v0.zip"
    model = BaselinesDDPG.load(path, env=gym.make("AuboReachFixed-v0"))
    assert model.tau == pytest.approx(0.1) and model.critic_learning_rate == 0.002 and model.random_eps == 0.2
    assert model.num_timesteps == 200


@pytest.mark.parametrize(
    "args,message",
    [
        (["--variant", "B2"], "argument --variant: 'B2' must look like A10C10"),
        (["--variant=A0C3"], "'A0C3' must look like A10C10"),
        (
            ["--algo", "ddpg_her", "--variant", "A2C2"],
            "--variant A2C2 sets AACHER's actors and critics: use it with --algo aacher",
        ),
        (["--variant", "A2C2", "-params", "n_actors:3"], "-params n_actors:3 both set n_actors: give one"),
        (["-conf", "no_such.yml"], "-conf no_such.yml: no such file"),
        (["-conf", "{broken}"], "broken.yml is not valid YAML"),
        (["--env", "CartPole-v1"], "aacher.yml has no section for --env CartPole-v1 (it has FetchReach-v4,"),
    ],
)
def test_bad_arguments_exit_2_with_one_message_and_no_traceback(args, message, train, tmp_path, capsys):
    broken = tmp_path / "broken.yml"
    broken.write_text("FetchReach-v4: [1, 2\n")
    args = [arg.format(broken=broken) for arg in args]
    assert train(["--algo", "aacher", "--env", "FetchReach-v4", *args]) == 2  # a later --algo or --env wins
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_without_the_shipped_configs_the_error_says_to_pass_conf(train, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(zoo, "ZOO_CONFIGS", tmp_path / "missing")  # an install without the shipped configs
    assert train(["--algo", "aacher", "--env", "FetchPush-v4"]) == 2
    assert "pass -conf path/to/aacher.yml from the project's zoo_configs/ folder" in capsys.readouterr().err


def test_help_describes_both_algorithms_and_train_help_lists_our_options(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # argparse wraps its help to the terminal's width
    assert zoo.main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "--algo ddpg_her  OpenAI baselines' DDPG+HER (sb3_aacher.presets.BaselinesDDPG)" in text
    assert "--variant A{D}C{P}" in text and "-optimize" in text and "random_eps..." not in text
    assert zoo.main(["train", "--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: aacher-zoo train") and "--variant A{D}C{P}" in text
    assert re.search(r"--variant A\{D\}C\{P\} +D actors and P critics on top of the config", text)
    assert f"Without it: {zoo.ZOO_CONFIGS}/ (aacher.yml for --algo aacher, ddpg_her.yml for --algo ddpg_her)" in text
    assert zoo.main(["trian"]) == 2
    assert "unknown script 'trian': use one of train, enjoy" in capsys.readouterr().err


def test_the_samplers_search_ga_tunes_space_and_make_its_keywords():
    """Optuna draws ga-tune's six ddpg_her genes on the GA's grid and turns them into the keywords best.yaml holds."""
    from ga_tune.targets import get_target
    from sb3_aacher.zoo_hyperparams import CONVERTERS, SAMPLERS

    target = get_target("ddpg_her")
    options = {**target.option_defaults(), "env": "FetchReach-v4"}
    space = target.default_space(**options)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for algo in ("aacher", "ddpg_her"):
        trial = study.ask()
        keywords = SAMPLERS[algo](trial, 4, 1, {})
        assert {name: (d.low, d.high, d.step) for name, d in trial.distributions.items()} == {
            gene.name: (gene.low, gene.high, gene.step) for gene in space.genes
        }
        best = target.make(**options).best_config(trial.params)["FetchReach-v4"]
        assert keywords == pytest.approx({key: best[key] for key in keywords})
        assert CONVERTERS[algo](trial.params) == keywords  # what --trial-id reloads
    top = optuna.trial.FixedTrial({name: 0.5 for name in GENES} | {"gamma": 1.0})
    assert SAMPLERS["aacher"](top, 4, 1, {})["gamma"] == 1.0  # the grid's top trains (the clip has no lower bound)


@pytest.mark.parametrize("algo,cls,extra", [("aacher", AACHER, ["--variant", "A2C2"]), ("ddpg_her", BaselinesDDPG, [])])
def test_optimize_runs_optuna_trials_whose_models_have_the_sampled_values(algo, cls, extra, train, tmp_path):
    config = {"n_timesteps": 100, "n_actors": 1, "learning_starts": 0, "train_freq": [100, "step"], "gradient_steps": 2}
    command = ["--algo", algo, "--env", "FetchReach-v4", "-conf", str(write_config(tmp_path / "opt.yml", **config)), *extra]
    storage = tmp_path / "study.log"
    study_args = ["--storage", str(storage), "--study-name", "s"]
    budget = ["-n", "100", "--n-trials", "2", "--n-evaluations", "1", "--eval-episodes", "1"]
    quiet = ["--sampler", "random", "--pruner", "none", "--no-optim-plots"]
    trials = ["--optimization-log-path", str(tmp_path / "trials")]
    assert train([*command, "-optimize", *budget, *quiet, *study_args, *trials]) == 0

    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER

    study = optuna.load_study(
        study_name="s", storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    )
    assert [trial.state for trial in study.trials] == [optuna.trial.TrialState.COMPLETE] * 2
    accepted = _accepted_keywords(cls)
    for trial in study.trials:
        assert set(trial.params) == GENES
        keywords = HYPERPARAMS_CONVERTER[algo](trial.params)  # rl-zoo3 looks the converter up by --algo
        assert set(keywords) <= accepted
        model = cls.load(tmp_path / "trials" / f"trial_{trial.number}" / "best_model.zip", env=gym.make("FetchReach-v4"))
        assert {key: getattr(model, key) for key in keywords} == pytest.approx(keywords)
        assert model.n_actors == (2 if algo == "aacher" else 1)

    # A stored trial trains again through the converter (rl-zoo3 skips --trial-id 0, which is falsy there).
    assert train([*command, "-n", "20", *study_args, "--trial-id", "1"]) == 0
    saved = saved_config(train.logs, algo, "FetchReach-v4", run=2)  # run 1 is the study's
    expected = {**TINY, **config, **HYPERPARAMS_CONVERTER[algo](study.trials[1].params)}
    assert saved == ({**expected, "n_actors": 2, "n_critics": 2} if algo == "aacher" else expected)


def test_the_core_and_ga_tune_never_import_rl_zoo_or_optuna():
    code = (
        "import sys; import sb3_aacher, sb3_aacher.presets, sb3_aacher.zoo, ga_tune.cli; from sb3_aacher import AACHER; "
        "from ga_tune.targets import get_target; get_target('ddpg_her'); get_target('aacher'); "
        "bad = [m for m in ('rl_zoo3', 'optuna', 'sb3_aacher.zoo_hyperparams') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
