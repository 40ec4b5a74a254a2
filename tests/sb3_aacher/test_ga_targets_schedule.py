"""``--schedule`` of the DDPG+HER targets: the authors' (default) builds one target update per cycle, simultaneous
gradients, Xavier init and baselines' normaliser; ``per-step`` builds SB3's."""

from __future__ import annotations

import pytest

from ga_tune.errors import ConfigError
from ga_tune.targets import get_target
from sb3_aacher.experiment import make_envs
from sb3_aacher.ga_targets import ddpg_her as ddpg_her_module
from sb3_aacher.ga_targets.rl import normalizer


def _built_model(monkeypatch, schedule: str | None):
    built = {}

    def capture(make_model, settings, seed, *, normalize=True):
        env, eval_env = make_envs(settings.env, n_envs=1, seed=seed, normalize=normalizer(settings) if normalize else None)
        built.update(model=make_model(env), env=env)
        return 0.0, {}

    monkeypatch.setattr(ddpg_her_module, "run_fitness", capture)
    spec = get_target("ddpg_her")
    options = {**spec.option_defaults(), "env": "FetchReach-v4", "n_batches": 7, "buffer_size": 1000}
    if schedule is not None:
        options["schedule"] = schedule
    target = spec.make(**options)
    target({"polyak": 0.9}, seed=0)
    return built["model"], built["env"], target


def test_the_authors_schedule_is_the_default(monkeypatch):
    model, env, target = _built_model(monkeypatch, None)
    assert model.target_update_interval == 7 and model.simultaneous_gradients is True
    assert model.tau == pytest.approx(0.1)  # the polyak gene, applied once per cycle
    assert model.policy.weight_init == "xavier_uniform"
    assert (env.raw_clip_obs, env.std_eps) == (200.0, 0.01)
    zoo = target.best_config({"polyak": 0.9})["FetchReach-v4"]
    assert (zoo["target_update_interval"], zoo["gradient_steps"], zoo["tau"]) == (7, 7, pytest.approx(0.1))


def test_per_step_is_sb3s_schedule(monkeypatch):
    model, env, target = _built_model(monkeypatch, "per-step")
    assert model.target_update_interval == 1 and model.simultaneous_gradients is False
    assert model.policy.weight_init == "default"
    assert (env.raw_clip_obs, env.std_eps) == (None, None)
    zoo = target.best_config({})["FetchReach-v4"]
    assert "target_update_interval" not in zoo and "weight_init" not in zoo["policy_kwargs"]


def test_unknown_schedule_is_a_config_error():
    spec = get_target("ddpg_her")
    with pytest.raises(ConfigError, match="schedule='sometimes'"):
        spec.make(**{**spec.option_defaults(), "env": "FetchReach-v4", "schedule": "sometimes"})


def test_the_sb3_target_has_no_schedule_flag():
    assert "schedule" not in get_target("sb3").option_defaults()
    assert get_target("aacher").option_defaults()["schedule"] == "authors"
