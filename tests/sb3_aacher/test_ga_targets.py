"""The RL targets for real: a tiny ``ga-tune --target ddpg_her --env FetchReach-v4`` run through the CLI, and AACHER."""

import json

import pytest
import yaml

from ga_tune.cli import main
from ga_tune.targets import get_target

TINY = [
    "--max-epochs",
    "2",
    "--n-cycles",
    "1",
    "--n-batches",
    "5",
    "--n-test-episodes",
    "2",
    "--buffer-size",
    "5000",
    "--batch-size",
    "64",
]


def test_tiny_ddpg_her_run_through_the_cli(tmp_path):
    out = tmp_path / "reach"
    argv = [
        "--target",
        "ddpg_her",
        "--env",
        "FetchReach-v4",
        "--population",
        "2",
        "--generations",
        "1",
        "--pairs",
        "1",
        "--workers",
        "2",
        "--timeout",
        "300",
        "--out",
        str(out),
        "--no-progress",
        *TINY,
    ]
    assert main(argv) == 0
    records = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    assert sorted(r["eval_id"] for r in records) == list(range(4))  # 2 random, then 2 children of one pair
    for record in records:
        assert record["status"] == "ok", record["error"]
        assert set(record["params"]) == {"polyak", "gamma", "critic_lr", "actor_lr", "random_eps", "noise_eps"}
        if record["cached_from"] is None:
            metrics = record["metrics"][0]
            n = metrics["epochs_run"]
            assert 1 <= n <= 2 and len(metrics["success"]) == len(metrics["reward"]) == n
            assert metrics["env_steps"] == [100 * (i + 1) for i in range(n)]  # 1 cycle x 2 episodes x 50 steps
            reached = metrics["epochs_to_target"]
            assert record["fitness"] == (1.0 / reached if reached else 0.0)
            assert record["wall_time"] > 0 and record["worker"]
    best = yaml.safe_load((out / "best.yaml").read_text())
    hyper = best["FetchReach-v4"]
    top = max((r for r in records), key=lambda r: (r["fitness"], -r["eval_id"]))
    assert hyper["tau"] == pytest.approx(1 - top["params"]["polyak"]) and hyper["gamma"] == top["params"]["gamma"]
    assert hyper["critic_learning_rate"] == top["params"]["critic_lr"]
    assert hyper["replay_buffer_class"] == "FastHerReplayBuffer"
    assert hyper["policy_kwargs"] == "dict(net_arch=[256, 256, 256], weight_init='xavier_uniform')"
    assert hyper["train_freq"] == [100, "step"] and hyper["target_update_interval"] == 5  # once per cycle of 5 steps
    assert (out / "report" / "ga_progress.png").stat().st_size > 10_000
    assert "ga-tune report" in (out / "report" / "summary.md").read_text()
    assert main(["report", str(out)]) == 0


def test_aacher_target_tunes_the_ensemble_size_when_given_a_range():
    spec = get_target("aacher")
    options = {
        **spec.option_defaults(),
        "env": "FetchReach-v4",
        "n_actors": "1:4",
        "n_critics": "3",
        "max_epochs": 2,
        "n_cycles": 1,
        "n_batches": 5,
        "n_test_episodes": 2,
        "buffer_size": 5000,
        "batch_size": 64,
    }
    space = spec.default_space(**options)
    assert space.names[-1] == "n_actors" and "n_critics" not in space.names and space.genes[-1].n_levels == 4
    target = spec.make(**options)
    params = {
        "polyak": 0.95,
        "gamma": 0.98,
        "critic_lr": 0.001,
        "actor_lr": 0.001,
        "random_eps": 0.3,
        "noise_eps": 0.2,
        "n_actors": 2,
    }
    fitness, metrics = target(params, seed=0)
    assert 1 <= metrics["epochs_run"] <= 2 and fitness == (
        1.0 / metrics["epochs_to_target"] if metrics["epochs_to_target"] else 0.0
    )
    assert all(q is not None for q in metrics["train_q_mean"])  # AACHER logs train/q_mean
    zoo = target.best_config(params)["FetchReach-v4"]
    assert (zoo["n_actors"], zoo["n_critics"], zoo["tau"], zoo["action_l2"]) == (2, 3, 0.05, 1.0)


def test_aacher_target_genes_override_its_flags(monkeypatch):
    """A --space may tune batch size, gradient steps per cycle, layer norm and the clipped target: the model gets them."""
    import sb3_aacher

    built, train_calls = [], []

    class RecordingAACHER(sb3_aacher.AACHER):
        def __init__(self, *args, **kwargs):
            built.append(kwargs)
            super().__init__(*args, **kwargs)

        def train(self, gradient_steps, batch_size=100):
            train_calls.append((gradient_steps, batch_size))
            super().train(gradient_steps, batch_size)

    monkeypatch.setattr(sb3_aacher, "AACHER", RecordingAACHER)
    spec = get_target("aacher")
    options = {**spec.option_defaults(), "env": "FetchReach-v4", "n_actors": "1:3", "n_critics": "2", "max_epochs": 1}
    options.update(n_cycles=1, n_batches=5, n_test_episodes=1, buffer_size=5000, batch_size=64)
    target = spec.make(**options)
    params = {"gamma": 0.9, "n_actors": 3, "n_critics": 1, "batch_size": 32, "n_batches": 3, "layer_norm": 1, "clip_return": 1}
    fitness, metrics = target(params, seed=0)
    assert metrics["epochs_run"] == 1 and metrics["env_steps"] == [100]
    kwargs = built[0]
    assert (kwargs["n_actors"], kwargs["n_critics"], kwargs["batch_size"], kwargs["clip_return"]) == (3, 1, 32, True)
    assert kwargs["policy_kwargs"]["layer_norm"] is True and kwargs["gamma"] == 0.9
    assert train_calls == [(3, 32)]  # one cycle of the gene's 3 gradient steps on batches of 32
    # the authors' schedule (the default): one target update per cycle of the gene's gradient steps
    assert (kwargs["target_update_interval"], kwargs["simultaneous_gradients"]) == (3, True)
    assert kwargs["policy_kwargs"]["weight_init"] == "xavier_uniform"
    zoo = target.best_config(params)["FetchReach-v4"]
    assert (zoo["batch_size"], zoo["gradient_steps"], zoo["n_actors"], zoo["n_critics"], zoo["clip_return"]) == (
        32,
        3,
        3,
        1,
        True,
    )
    assert zoo["policy_kwargs"] == "dict(net_arch=[256, 256, 256], layer_norm=True, weight_init='xavier_uniform')"
    assert (zoo["target_update_interval"], zoo["simultaneous_gradients"]) == (3, True)
    assert zoo["normalize"] == "dict(norm_obs=True, norm_reward=False, clip_obs=5.0, raw_clip_obs=200.0, std_eps=0.01)"
    flags = target.best_config({"n_actors": 2})["FetchReach-v4"]  # without the genes, the flags
    assert (flags["batch_size"], flags["gradient_steps"], flags["n_critics"], flags["clip_return"]) == (64, 5, 2, False)
    assert flags["policy_kwargs"] == "dict(net_arch=[256, 256, 256], layer_norm=False, weight_init='xavier_uniform')"
    assert flags["target_update_interval"] == 5


def test_sb3_target_runs_any_algorithm_by_name(tmp_path):
    spec = get_target("sb3")
    hyper = tmp_path / "td3.yaml"
    hyper.write_text("policy_delay: 1\n")
    options = {
        **spec.option_defaults(),
        "env": "FetchReach-v4",
        "algo": "td3",
        "hyperparams": str(hyper),
        "max_epochs": 1,
        "n_cycles": 1,
        "n_batches": 2,
        "n_test_episodes": 1,
        "buffer_size": 5000,
        "batch_size": 32,
    }
    target = spec.make(**options)
    fitness, metrics = target({"gamma": 0.9, "random_eps": 0.2}, seed=0)
    assert metrics["epochs_run"] == 1 and metrics["env_steps"] == [100] and fitness in (0.0, 1.0)
    zoo = target.best_config({"gamma": 0.9})["FetchReach-v4"]
    assert zoo["policy_delay"] == 1 and zoo["gamma"] == 0.9 and zoo["replay_buffer_class"] == "HerReplayBuffer"
    from ga_tune.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown --algo 'tdd3'"):
        spec.make(**{**options, "algo": "tdd3"})
    hyper.write_text("policy_dealy: 1\n")
    with pytest.raises(ConfigError, match=r"\['policy_dealy'\] are not keywords of td3; its keywords: .*policy_delay"):
        spec.make(**options)
    from ga_tune.space import FloatGene, LogFloatGene, SearchSpace

    spec.check_space(
        SearchSpace([FloatGene("gamma", 0.9, 1.0, 0.01), LogFloatGene("learning_rate"), FloatGene("random_eps")]), **options
    )
    with pytest.raises(ConfigError, match=r"genes \['buffersize'\] are not hyperparameters of target 'sb3 --algo td3'"):
        spec.check_space(SearchSpace([FloatGene("buffersize")]), **options)
